//! Exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012, "Distance Transforms of
//! Sampled Functions") with the feature transform (index of the nearest feature cell).
//!
//! Two separable passes of the 1D lower-envelope-of-parabolas algorithm: columns, then rows.
//! O(n) in the number of cells; distances in metres for square cells of `cell_size`.

use rayon::prelude::*;

use crate::grid::Grid;

const FAR: f64 = 1e20;

/// 1D squared-distance transform of `f` (sampled at unit spacing) into `d`, with the index of the
/// minimising sample in `arg`. `v`, `z` are scratch of length n and n+1.
fn dt1d(f: &[f64], d: &mut [f64], arg: &mut [usize], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let inter = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let mut s = inter(q, v[k]);
        // z[0] is -inf, so this stops at k = 0 at the latest.
        while s <= z[k] {
            k -= 1;
            s = inter(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        d[q] = dq * dq + f[p];
        arg[q] = p;
    }
}

/// Row of the nearest `true` cell in the same column, for every cell of a row-major `w` x `h`
/// mask (`u32::MAX` when the column has none). Ties go to the upper (lower-index) row, as in the
/// lower envelope of [`dt1d`]. Two row-major sweeps (down, then up) with one running value per
/// column: the binary-mask case of the column pass, without parabolas or transposes.
fn nearest_in_columns(mask: &[bool], w: usize, h: usize) -> Vec<u32> {
    let mut fr = vec![u32::MAX; w * h];
    let mut last = vec![u32::MAX; w];
    for r in 0..h {
        let row = &mask[r * w..(r + 1) * w];
        let out = &mut fr[r * w..(r + 1) * w];
        for c in 0..w {
            if row[c] {
                last[c] = r as u32;
            }
            out[c] = last[c];
        }
    }
    last.fill(u32::MAX);
    for r in (0..h).rev() {
        let r32 = r as u32;
        let row = &mask[r * w..(r + 1) * w];
        let out = &mut fr[r * w..(r + 1) * w];
        for c in 0..w {
            if row[c] {
                last[c] = r32;
            }
            let (up, down) = (out[c], last[c]);
            // `wrapping_sub` turns a missing side (u32::MAX) into a huge distance.
            if down != u32::MAX && (up == u32::MAX || down - r32 < r32.wrapping_sub(up)) {
                out[c] = down;
            }
        }
    }
    fr
}

/// Distance (metres) from every cell to the nearest `true` cell (`f32::INFINITY` when the mask
/// is empty). The distance alone: 8 bytes per cell while it runs (the column pass and the
/// output), not the 12 of [`edt_with_nearest`].
pub fn edt(mask: &Grid<bool>, cell_size: f64) -> Grid<f32> {
    edt_impl(mask, cell_size, false).0
}

/// Distance (metres) from every cell to the nearest `true` cell, and the linear index of that cell
/// (`u32::MAX` and `f32::INFINITY` when the mask is empty).
pub fn edt_with_nearest(mask: &Grid<bool>, cell_size: f64) -> (Grid<f32>, Grid<u32>) {
    let (d, n) = edt_impl(mask, cell_size, true);
    (d, n.expect("asked for"))
}

fn edt_impl(mask: &Grid<bool>, cell_size: f64, nearest: bool) -> (Grid<f32>, Option<Grid<u32>>) {
    let w = mask.width();
    let h = mask.height();
    if !mask.data().iter().any(|&m| m) {
        return (
            Grid::new(w, h, f32::INFINITY),
            nearest.then(|| Grid::new(w, h, u32::MAX)),
        );
    }
    // Pass 1: along each column, the row of the nearest feature (exact for a binary mask).
    let col_fr = nearest_in_columns(mask.data(), w, h);
    // Pass 2: along each row, the lower envelope of the column results (squared cells).
    let scratch = || {
        (
            vec![0.0; w],
            vec![0.0; w],
            vec![0usize; w],
            vec![0usize; w],
            vec![0.0; w + 1],
        )
    };
    type Scratch = (Vec<f64>, Vec<f64>, Vec<usize>, Vec<usize>, Vec<f64>);
    let row = |(f, d, arg, v, z): &mut Scratch,
               r: usize,
               out_d: &mut [f32],
               mut out_n: Option<&mut [u32]>| {
        let fr_row = &col_fr[r * w..(r + 1) * w];
        for (fc, &fr) in f.iter_mut().zip(fr_row) {
            *fc = if fr == u32::MAX {
                FAR
            } else {
                let dr = r as f64 - f64::from(fr);
                dr * dr
            };
        }
        dt1d(f, d, arg, v, z);
        for c in 0..w {
            let fc = arg[c];
            let fr = fr_row[fc] as usize;
            if d[c] >= FAR {
                out_d[c] = f32::INFINITY;
            } else {
                out_d[c] = (d[c].sqrt() * cell_size) as f32;
                if let Some(n) = out_n.as_deref_mut() {
                    n[c] = (fr * w + fc) as u32;
                }
            }
        }
    };
    let mut dist = vec![0.0f32; w * h];
    let near = if nearest {
        let mut near = vec![u32::MAX; w * h];
        dist.par_chunks_mut(w)
            .zip(near.par_chunks_mut(w))
            .enumerate()
            .for_each_init(scratch, |s, (r, (out_d, out_n))| {
                row(s, r, out_d, Some(out_n))
            });
        Some(Grid::from_vec(w, h, near).expect("size"))
    } else {
        dist.par_chunks_mut(w)
            .enumerate()
            .for_each_init(scratch, |s, (r, out_d)| row(s, r, out_d, None));
        None
    };
    (Grid::from_vec(w, h, dist).expect("size"), near)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cache-friendly tiled transpose of a row-major `w` x `h` array into a row-major `h` x `w` one.
    fn transpose<T: Copy + Default>(src: &[T], w: usize, h: usize) -> Vec<T> {
        const TILE: usize = 32;
        let mut out = vec![T::default(); w * h];
        for r0 in (0..h).step_by(TILE) {
            for c0 in (0..w).step_by(TILE) {
                for r in r0..(r0 + TILE).min(h) {
                    for c in c0..(c0 + TILE).min(w) {
                        out[c * h + r] = src[r * w + c];
                    }
                }
            }
        }
        out
    }

    /// The previous implementation (column parabolas over transposes), kept as an exact oracle.
    fn edt_reference(mask: &Grid<bool>, cell_size: f64) -> (Grid<f32>, Grid<u32>) {
        let w = mask.width();
        let h = mask.height();
        if !mask.data().iter().any(|&m| m) {
            return (Grid::new(w, h, f32::INFINITY), Grid::new(w, h, u32::MAX));
        }
        // Pass 1: along each column (in squared cells), remembering the row of the nearest feature.
        // Columns are made contiguous by a tiled transpose, so both passes read memory in order.
        let f_cols: Vec<f64> = transpose(mask.data(), w, h)
            .into_iter()
            .map(|m| if m { 0.0 } else { FAR })
            .collect();
        let mut col_d = vec![0.0f64; w * h]; // column-major: [c * h + r]
        let mut col_arg = vec![0usize; w * h];
        col_d
            .par_chunks_mut(h)
            .zip(col_arg.par_chunks_mut(h))
            .zip(f_cols.par_chunks(h))
            .for_each_init(
                || (vec![0usize; h], vec![0.0; h + 1]),
                |(v, z), ((d, arg), f)| dt1d(f, d, arg, v, z),
            );
        drop(f_cols);
        let row_d = transpose(&col_d, h, w);
        drop(col_d);
        let row_arg = transpose(&col_arg, h, w);
        drop(col_arg);
        // Pass 2: along each row over the column results.
        let mut dist = vec![0.0f32; w * h];
        let mut near = vec![u32::MAX; w * h];
        dist.par_chunks_mut(w)
            .zip(near.par_chunks_mut(w))
            .enumerate()
            .for_each_init(
                || {
                    (
                        vec![0.0; w],
                        vec![0usize; w],
                        vec![0usize; w],
                        vec![0.0; w + 1],
                    )
                },
                |(d, arg, v, z), (r, (out_d, out_n))| {
                    let f = &row_d[r * w..(r + 1) * w];
                    let fr_row = &row_arg[r * w..(r + 1) * w];
                    dt1d(f, d, arg, v, z);
                    for c in 0..w {
                        let fc = arg[c];
                        let fr = fr_row[fc];
                        if d[c] >= FAR {
                            out_d[c] = f32::INFINITY;
                        } else {
                            out_d[c] = (d[c].sqrt() * cell_size) as f32;
                            out_n[c] = (fr * w + fc) as u32;
                        }
                    }
                },
            );
        (
            Grid::from_vec(w, h, dist).expect("size"),
            Grid::from_vec(w, h, near).expect("size"),
        )
    }

    #[test]
    fn matches_brute_force() {
        let w = 37;
        let h = 23;
        let mut state = 12345u64;
        let mask = Grid::from_fn(w, h, |_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % 29 == 0
        });
        let feats: Vec<(usize, usize)> = (0..w * h)
            .filter(|&i| mask.data()[i])
            .map(|i| mask.col_row(i))
            .collect();
        let (d, n) = edt_with_nearest(&mask, 2.0);
        for r in 0..h {
            for c in 0..w {
                let best = feats
                    .iter()
                    .map(|&(fc, fr)| {
                        (((fc as f64 - c as f64).powi(2) + (fr as f64 - r as f64).powi(2)).sqrt())
                            * 2.0
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!((f64::from(*d.at(c, r)) - best).abs() < 1e-3, "({c},{r})");
                let (fc, fr) = mask.col_row(*n.at(c, r) as usize);
                assert!(*mask.at(fc, fr));
                let dn =
                    ((fc as f64 - c as f64).powi(2) + (fr as f64 - r as f64).powi(2)).sqrt() * 2.0;
                assert!((dn - best).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn empty_mask_is_infinite() {
        let (d, n) = edt_with_nearest(&Grid::new(4, 3, false), 1.0);
        assert!(d.data().iter().all(|v| v.is_infinite()));
        assert!(n.data().iter().all(|&v| v == u32::MAX));
    }

    fn random_mask(w: usize, h: usize, seed: u64, one_in: u64) -> Grid<bool> {
        let mut state = seed;
        Grid::from_fn(w, h, |_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % one_in == 0
        })
    }

    #[test]
    fn identical_to_the_parabola_column_pass() {
        for (w, h, seed, one_in) in [
            (37, 23, 1, 29),
            (64, 50, 2, 3),
            (90, 70, 3, 400),
            (200, 3, 4, 50),
            (3, 200, 5, 50),
            (1, 1, 6, 1),
            (41, 43, 7, 2000),
        ] {
            let mask = random_mask(w, h, seed, one_in);
            if !mask.data().iter().any(|&m| m) {
                continue;
            }
            let (d0, n0) = edt_reference(&mask, 85.0);
            let (d1, n1) = edt_with_nearest(&mask, 85.0);
            assert_eq!(d0.data(), d1.data(), "{w}x{h}");
            assert_eq!(n0.data(), n1.data(), "{w}x{h}");
            assert_eq!(
                edt(&mask, 85.0).data(),
                d1.data(),
                "{w}x{h}: distance alone"
            );
        }
    }

    #[test]
    fn real_tile_transform_is_unchanged() {
        use crate::progress::NoProgress;
        let path = crate::data_dir().join("S33W070.hgt");
        if !path.is_file() {
            eprintln!("skipping: {} not found", path.display());
            return;
        }
        let dem = crate::dem::open(&path).unwrap();
        let t = crate::terrain::Terrain::from_dem(
            &dem,
            &crate::terrain::TerrainParams::default(),
            &mut NoProgress,
        )
        .unwrap();
        let mask = crate::valley::flow::detect(&t, &Default::default(), &mut NoProgress)
            .unwrap()
            .mask;
        let (d0, n0) = edt_reference(&mask, t.cell_size());
        let (d1, n1) = edt_with_nearest(&mask, t.cell_size());
        assert_eq!(d0.data(), d1.data());
        assert_eq!(n0.data(), n1.data());
    }
}
