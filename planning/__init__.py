"""Mission planning: the predictive energy model and the planners."""
