"""The profiles shipped with mslice, as TOML files; read through mslice.profile."""
