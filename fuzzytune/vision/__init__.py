"""Image measurements of the stereo head: ZNCC fusion index, depth, disparity."""
