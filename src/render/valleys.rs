//! The valley detector's picture: the whole workspace's shaded relief with every valley cell
//! marked, graticule, scale bar, north arrow, colour bar and a legend, in the map's look.

use super::figure::Figure;
use super::map2d::{MapStyle, map_figure};
use super::scene::{Framing, Scene};
use super::style::{RenderError, Theme};
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// The valley map of `terrain` titled `title`.
pub fn valleys_figure(
    terrain: &Terrain,
    valleys: &ValleyMap,
    title: &str,
    theme: &Theme,
) -> Result<Figure, RenderError> {
    let (w, h) = terrain.extent();
    let mut scene = Scene::new(terrain, &[], (w / 2.0, h / 2.0), (w / 2.0, h / 2.0), title);
    scene.valleys = Some(valleys);
    scene.framing = Framing::Workspace;
    let style = MapStyle {
        theme: Theme {
            valley: [215, 25, 28],
            ..theme.clone()
        },
        title: Some(title.to_string()),
        subtitle: Some(format!(
            "{} valley cells ({}) on a {} × {} grid at {:.0} m",
            valleys.len(),
            valleys.method,
            terrain.width(),
            terrain.height(),
            terrain.cell_size()
        )),
        endpoints: false,
        valley_cells: true,
        ..MapStyle::default()
    };
    map_figure(&scene, &style)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    #[test]
    fn valley_cells_are_marked_and_listed() {
        let t = Terrain::from_fn(80, 60, 30.0, "v", |x, y| {
            1000.0 + 0.3 * (x - 1200.0).abs() + 0.05 * y
        })
        .unwrap();
        let mask = Grid::from_fn(80, 60, |c, _| c == 40);
        let score = mask.map(|b| if *b { 1.0 } else { 0.0 });
        let v = ValleyMap::from_mask(&t, mask, score, "test");
        let f = valleys_figure(&t, &v, "Valleys", &Theme::default()).unwrap();
        assert!(
            f.texts()
                .iter()
                .any(|t| t.text.starts_with("Valley cells (60)"))
        );
        let img = f.to_image();
        let red = img.pixels().iter().filter(|p| **p == [215, 25, 28]).count();
        assert!(red >= 60, "{red}");
    }
}
