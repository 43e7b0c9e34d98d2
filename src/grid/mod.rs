//! Raster containers and georeferencing: [`Grid`], [`GeoTransform`], [`Crs`].
//!
//! Conventions used everywhere in thalweg:
//! - grids are row-major, row 0 is the **north** edge, column 0 the **west** edge;
//! - a [`GeoTransform`] always refers to the **outer corner** of pixel (0, 0) ("pixel is area"),
//!   so the centre of pixel `(col, row)` is at `transform.apply(col + 0.5, row + 0.5)`. Readers of
//!   "pixel is point" data (SRTM `.hgt`, GeoTIFF `RasterPixelIsPoint`, ESRI `xllcenter`) shift by
//!   half a pixel on the way in and record the original convention in [`PixelIs`].

pub mod crs;

pub use crs::{Crs, CrsError};

/// The eight neighbour steps `(d_col, d_row)` clockwise from north (row 0 is north): N, NE,
/// E, SE, S, SW, W, NW — the order of D8 flow directions and of geomorphon patterns.
pub const COMPASS_8: [(isize, isize); 8] = [
    (0, -1),
    (1, -1),
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
];

/// The 8-neighbourhood as `(dc, dr, length in cells)`: the four axis moves, then the four
/// diagonals (√2).
pub const EIGHT_MOVES: [(isize, isize, f64); 8] = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, std::f64::consts::SQRT_2),
    (1, -1, std::f64::consts::SQRT_2),
    (-1, 1, std::f64::consts::SQRT_2),
    (-1, -1, std::f64::consts::SQRT_2),
];

use serde::{Deserialize, Serialize};

/// A dense row-major 2D raster of `T`.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A `width` x `height` grid filled with `value`.
    pub fn new(width: usize, height: usize, value: T) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }
}

impl<T> Grid<T> {
    /// Wraps a row-major vector. Returns `None` when `data.len() != width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Option<Self> {
        (width.checked_mul(height) == Some(data.len())).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// Builds a grid by calling `f(col, row)` for every cell.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for r in 0..height {
            for c in 0..width {
                data.push(f(c, r));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Number of columns.
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the grid has no cells.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Linear index of `(col, row)`; the caller guarantees it is inside.
    #[inline]
    pub fn index(&self, col: usize, row: usize) -> usize {
        row * self.width + col
    }

    /// `(col, row)` of a linear index.
    #[inline]
    pub fn col_row(&self, index: usize) -> (usize, usize) {
        (index % self.width, index / self.width)
    }

    /// The cell at `(col, row)`, or `None` outside the grid (one edge policy for every kernel).
    #[inline]
    pub fn get(&self, col: isize, row: isize) -> Option<&T> {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            None
        } else {
            Some(&self.data[row as usize * self.width + col as usize])
        }
    }

    /// The cell at `(col, row)`; panics outside the grid.
    #[inline]
    pub fn at(&self, col: usize, row: usize) -> &T {
        &self.data[row * self.width + col]
    }

    /// Mutable cell at `(col, row)`; panics outside the grid.
    #[inline]
    pub fn at_mut(&mut self, col: usize, row: usize) -> &mut T {
        &mut self.data[row * self.width + col]
    }

    /// The row-major cells.
    #[inline]
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The row-major cells, mutable.
    #[inline]
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Consumes the grid, returning its row-major cells.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// One row as a slice.
    #[inline]
    pub fn row(&self, row: usize) -> &[T] {
        &self.data[row * self.width..(row + 1) * self.width]
    }

    /// A new grid with `f` applied to every cell.
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Grid<U> {
        Grid {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(f).collect(),
        }
    }
}

/// Whether the raster's values describe pixel areas or point samples (as stored in the file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PixelIs {
    /// Each value is the mean over a pixel; the georeference names the pixel's corner.
    Area,
    /// Each value is a point sample; the georeference names the sample (e.g. SRTM `.hgt`).
    Point,
}

/// Affine map from pixel space `(col, row)` (corner of pixel (0, 0) at `(0, 0)`) to CRS units,
/// in GDAL's order: `x = c[0] + col*c[1] + row*c[2]`, `y = c[3] + col*c[4] + row*c[5]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoTransform(pub [f64; 6]);

impl GeoTransform {
    /// A north-up transform: outer corner `(x0, y0)` of the NW pixel, pixel size `dx` > 0 east and
    /// `dy` > 0 south.
    pub fn north_up(x0: f64, y0: f64, dx: f64, dy: f64) -> Self {
        Self([x0, dx, 0.0, y0, 0.0, -dy])
    }

    /// CRS coordinates of pixel-space point `(col, row)` (fractional; `+0.5` for centres).
    #[inline]
    pub fn apply(&self, col: f64, row: f64) -> (f64, f64) {
        let c = &self.0;
        (
            c[0] + col * c[1] + row * c[2],
            c[3] + col * c[4] + row * c[5],
        )
    }

    /// Pixel-space point of CRS coordinates `(x, y)`; `None` if the transform is singular.
    pub fn invert(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let c = &self.0;
        let det = c[1] * c[5] - c[2] * c[4];
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let dx = x - c[0];
        let dy = y - c[3];
        Some(((dx * c[5] - dy * c[2]) / det, (dy * c[1] - dx * c[4]) / det))
    }

    /// True when there is no rotation or shear term.
    pub fn is_north_up(&self) -> bool {
        self.0[2] == 0.0 && self.0[4] == 0.0 && self.0[1] > 0.0 && self.0[5] < 0.0
    }

    /// Pixel width and height in CRS units (absolute values of the diagonal terms).
    pub fn pixel_size(&self) -> (f64, f64) {
        (self.0[1].abs(), self.0[5].abs())
    }

    /// Bounds `(min_x, min_y, max_x, max_y)` of a `width` x `height` raster's outer edges.
    pub fn bounds(&self, width: usize, height: usize) -> (f64, f64, f64, f64) {
        let corners = [
            self.apply(0.0, 0.0),
            self.apply(width as f64, 0.0),
            self.apply(0.0, height as f64),
            self.apply(width as f64, height as f64),
        ];
        let mut b = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for (x, y) in corners {
            b.0 = b.0.min(x);
            b.1 = b.1.min(y);
            b.2 = b.2.max(x);
            b.3 = b.3.max(y);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_indexing_and_edges() {
        let g = Grid::from_fn(3, 2, |c, r| c + 10 * r);
        assert_eq!(*g.at(2, 1), 12);
        assert_eq!(g.get(-1, 0), None);
        assert_eq!(g.get(3, 0), None);
        assert_eq!(g.get(0, 2), None);
        assert_eq!(g.get(1, 1), Some(&11));
        assert_eq!(g.col_row(g.index(2, 1)), (2, 1));
        assert!(Grid::from_vec(2, 2, vec![0; 3]).is_none());
    }

    #[test]
    fn geotransform_round_trip() {
        let t = GeoTransform([100.0, 2.0, 0.5, 50.0, 0.25, -3.0]);
        let (x, y) = t.apply(7.5, 3.25);
        let (c, r) = t.invert(x, y).unwrap();
        assert!((c - 7.5).abs() < 1e-12 && (r - 3.25).abs() < 1e-12);
        let n = GeoTransform::north_up(0.0, 10.0, 1.0, 2.0);
        assert!(n.is_north_up());
        assert_eq!(n.bounds(4, 5), (0.0, 0.0, 4.0, 10.0));
    }
}
