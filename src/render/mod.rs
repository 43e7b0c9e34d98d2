//! Pictures: 2D map, 3D perspective view and elevation profile (PNG).
