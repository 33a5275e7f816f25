"""Node glue shared by every dicycle package: how nodes declare parameters, spin, start and end."""
