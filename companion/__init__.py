"""The companion computer aboard the wall-climbing robot. It never imports sitl."""
