"""Image helpers shared by training and inference, so both see objects framed the same way."""
