"""Stereo traversability mapping and the laser virtual bumper (section 2.9).

- `stereo_params`: the validated stereo TOML (SGBM, filters, cloud);
- `stereo`: rectification, SGBM disparity and filters, 3-D points in `map`, Open3D cloud;
- `patch_fit`: vectorised per-patch plane fits (slope, roughness, step, evenness);
- `traversability`: the rolling, certainty-fused grid and its exports;
- `bumper`: the laser virtual bumper.
"""
