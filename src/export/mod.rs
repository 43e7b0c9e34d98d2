//! Route writers: GeoJSON, KML, GPX, CSV and QGroundControl `.plan`.

pub mod geojson;
