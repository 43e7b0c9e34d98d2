//! Valley cells as polylines (vectorised thalwegs): the valley mask is thinned to a skeleton one
//! cell wide (Zhang–Suen thinning, 8-connected) and the skeleton is traced into lines between
//! its end points and junctions (closed loops are traced too).
//!
//! # Graph
//! Skeleton cells are joined to their 4-neighbours, and to a diagonal neighbour only when
//! neither of the two cells beside both is in the skeleton (otherwise the diagonal step would
//! close a three-cell triangle and split one line into stubs at every staircase corner). A
//! cell with two neighbours is inside a line; every other cell (an end or a junction) ends the
//! lines through it. Each edge of the graph is walked exactly once, so every skeleton cell
//! with a neighbour lies on at least one line and no segment is reported twice. Isolated
//! single cells (no neighbour) make no line.

use crate::grid::Grid;

/// One polyline: cell indices (`row · width + col`) along a thalweg, at least two.
pub type CellLine = Vec<usize>;

/// Thins `mask` to a one-cell-wide skeleton (Zhang–Suen; cells outside the grid count as
/// background). Every 8-connected component of the mask keeps at least one cell, and the
/// skeleton is a subset of the mask.
pub fn skeleton(mask: &Grid<bool>) -> Grid<bool> {
    let (w, h) = (mask.width(), mask.height());
    let mut s: Vec<bool> = mask.data().to_vec();
    let at = |s: &[bool], c: isize, r: isize| -> bool {
        c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h && s[r as usize * w + c as usize]
    };
    let mut del = Vec::new();
    loop {
        let mut changed = false;
        for pass in 0..2 {
            del.clear();
            for r in 0..h {
                for c in 0..w {
                    if !s[r * w + c] {
                        continue;
                    }
                    let (ci, ri) = (c as isize, r as isize);
                    // P2..P9 clockwise from north.
                    let p = [
                        at(&s, ci, ri - 1),
                        at(&s, ci + 1, ri - 1),
                        at(&s, ci + 1, ri),
                        at(&s, ci + 1, ri + 1),
                        at(&s, ci, ri + 1),
                        at(&s, ci - 1, ri + 1),
                        at(&s, ci - 1, ri),
                        at(&s, ci - 1, ri - 1),
                    ];
                    let b = p.iter().filter(|&&v| v).count();
                    if !(2..=6).contains(&b) {
                        continue;
                    }
                    let a = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                    if a != 1 {
                        continue;
                    }
                    let (n, e, so, we) = (p[0], p[2], p[4], p[6]);
                    // Pass 1: not (N·E·S) and not (E·S·W); pass 2: not (N·E·W) and not (N·S·W).
                    let ok = if pass == 0 {
                        !(e && so && (n || we))
                    } else {
                        !(n && we && (e || so))
                    };
                    if ok {
                        del.push(r * w + c);
                    }
                }
            }
            for &i in &del {
                s[i] = false;
            }
            changed |= !del.is_empty();
        }
        if !changed {
            break;
        }
    }
    Grid::from_vec(w, h, s).expect("same size as the mask")
}

/// The graph neighbours of skeleton cell `i` (see the module docs), at most 8.
fn neighbours(s: &Grid<bool>, i: usize, out: &mut Vec<usize>) {
    out.clear();
    let (w, h) = (s.width() as isize, s.height() as isize);
    let d = s.data();
    let (c, r) = ((i % w as usize) as isize, (i / w as usize) as isize);
    let on = |c: isize, r: isize| c >= 0 && r >= 0 && c < w && r < h && d[(r * w + c) as usize];
    for (dc, dr) in [(0, -1), (1, 0), (0, 1), (-1, 0)] {
        if on(c + dc, r + dr) {
            out.push(((r + dr) * w + c + dc) as usize);
        }
    }
    for (dc, dr) in [(1, -1), (1, 1), (-1, 1), (-1, -1)] {
        if on(c + dc, r + dr) && !on(c + dc, r) && !on(c, r + dr) {
            out.push(((r + dr) * w + c + dc) as usize);
        }
    }
}

/// Traces the skeleton `s` into polylines (see the module docs), in a deterministic order
/// (row-major by starting cell).
pub fn trace(s: &Grid<bool>) -> Vec<CellLine> {
    let d = s.data();
    let mut nb = Vec::with_capacity(8);
    let degree: Vec<u8> = (0..d.len())
        .map(|i| {
            if d[i] {
                neighbours(s, i, &mut nb);
                nb.len() as u8
            } else {
                0
            }
        })
        .collect();
    let mut walked = std::collections::HashSet::new();
    let key = |a: usize, b: usize| (a.min(b), a.max(b));
    let mut lines = Vec::new();
    let mut nb2 = Vec::with_capacity(8);
    // Walks from `from` through `first` until a node (degree ≠ 2) or an already walked edge.
    let mut walk = |from: usize, first: usize, walked: &mut std::collections::HashSet<_>| {
        let mut line = vec![from, first];
        walked.insert(key(from, first));
        let (mut prev, mut cur) = (from, first);
        while degree[cur] == 2 {
            neighbours(s, cur, &mut nb2);
            let Some(&next) = nb2
                .iter()
                .find(|&&n| n != prev && !walked.contains(&key(cur, n)))
            else {
                break;
            };
            walked.insert(key(cur, next));
            line.push(next);
            (prev, cur) = (cur, next);
        }
        line
    };
    // Lines from every end and junction, then the closed loops left.
    for pass in 0..2 {
        for (i, &deg) in degree.iter().enumerate() {
            if deg == 0 || ((deg == 2) != (pass == 1)) {
                continue;
            }
            neighbours(s, i, &mut nb);
            for &n in &nb.clone() {
                if !walked.contains(&key(i, n)) {
                    lines.push(walk(i, n, &mut walked));
                }
            }
        }
    }
    lines
}

/// The valley mask as polylines: [`skeleton`] then [`trace`].
pub fn thalweg_lines(mask: &Grid<bool>) -> Vec<CellLine> {
    trace(&skeleton(mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(rows: &[&str]) -> Grid<bool> {
        let w = rows[0].len();
        Grid::from_fn(w, rows.len(), |c, r| rows[r].as_bytes()[c] == b'#')
    }

    #[test]
    fn a_thick_straight_band_becomes_one_line() {
        let m = mask(&[
            "..........",
            ".########.",
            ".########.",
            ".########.",
            "..........",
        ]);
        let lines = thalweg_lines(&m);
        assert_eq!(lines.len(), 1, "{lines:?}");
        let l = &lines[0];
        assert!(l.len() >= 5, "{l:?}");
        // Along the middle row, consecutive cells adjacent.
        for p in l.windows(2) {
            let (a, b) = ((p[0] % 10, p[0] / 10), (p[1] % 10, p[1] / 10));
            assert!(a.0.abs_diff(b.0) <= 1 && a.1.abs_diff(b.1) <= 1);
        }
        assert!(l.iter().all(|&i| m.data()[i]));
    }

    #[test]
    fn a_junction_gives_three_lines_and_a_loop_one() {
        let t = mask(&["...#...", "...#...", "...#...", "#######", "......."]);
        let lines = thalweg_lines(&t);
        assert_eq!(lines.len(), 3, "{lines:?}");
        let ring = mask(&[".....", ".###.", ".#.#.", ".###.", "....."]);
        let lines = thalweg_lines(&ring);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert_eq!(lines[0].first(), lines[0].last());
        // Every skeleton cell is on a line.
        let s = skeleton(&ring);
        for (i, &on) in s.data().iter().enumerate() {
            assert!(!on || lines[0].contains(&i));
        }
    }

    #[test]
    fn isolated_cells_and_empty_masks_give_no_lines() {
        assert!(thalweg_lines(&mask(&["...", ".#.", "..."])).is_empty());
        assert!(thalweg_lines(&mask(&["...", "...", "..."])).is_empty());
    }
}
