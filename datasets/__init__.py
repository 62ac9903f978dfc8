"""The world and the rover as described: what is known before anything moves,
and what was recorded. Imports only third-party libraries."""
