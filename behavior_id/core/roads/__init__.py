"""Road geometry: reference paths, lane maps, and lane maps estimated from positions."""
