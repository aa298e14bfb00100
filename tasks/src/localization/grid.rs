//! The known map as an occupancy grid: made from the scenario's boxes, or read from a ROS
//! `map_server` map (its YAML and its PGM image, as `map_saver` writes them).

use crate::planning::costmap::Box2;
use thiserror::Error;

/// Cells per side at the most (a 250 m square at 5 cm).
const MAX_SIDE: usize = 5000;

/// An occupancy grid: cells occupied or not, row by row from the lower-left corner.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// The lower-left corner of cell (0, 0) in the world (m).
    pub origin: [f64; 2],
    /// Cell size (m).
    pub resolution: f64,
    /// Columns and rows.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Whether each cell is occupied, row by row from the bottom.
    pub occupied: Vec<bool>,
}

/// What is wrong with a map.
#[derive(Debug, Error, PartialEq)]
pub enum MapError {
    /// A key of the YAML is missing or malformed.
    #[error("map YAML: {0}")]
    Yaml(String),
    /// The image is not a PGM this reader knows.
    #[error("map image: {0}")]
    Image(String),
    /// The grid would be too large or empty.
    #[error("map of {0} x {1} cells: at most {MAX_SIDE} a side, at least 1")]
    Size(usize, usize),
}

/// The parameters of a `map_server` YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The image's file name, relative to the YAML's directory.
    pub image: String,
    /// Cell size (m).
    pub resolution: f64,
    /// The lower-left pixel's pose in the world (x, y, yaw; a yaw other than 0 is refused).
    pub origin: [f64; 3],
    /// Whether white is occupied.
    pub negate: bool,
    /// A cell whose occupancy probability is above this is occupied.
    pub occupied_thresh: f64,
}

impl MapYaml {
    /// Parses the YAML `map_server` reads (`image`, `resolution`, `origin`, `negate`,
    /// `occupied_thresh`, `free_thresh`; `mode` must be `trinary` or absent).
    pub fn parse(text: &str) -> Result<Self, MapError> {
        let mut image = None;
        let mut resolution = None;
        let mut origin = None;
        let mut negate = false;
        let mut occupied_thresh = 0.65;
        for line in text.lines() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let Some((key, value)) = line.split_once(':') else {
                return Err(MapError::Yaml(format!("`{line}` is not `key: value`")));
            };
            let value = value.trim();
            let number = |v: &str| {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| MapError::Yaml(format!("{}: `{v}` is not a number", key.trim())))
            };
            match key.trim() {
                "image" => image = Some(value.trim_matches(|c| c == '"' || c == '\'').to_string()),
                "resolution" => resolution = Some(number(value)?),
                "origin" => {
                    let inner = value
                        .strip_prefix('[')
                        .and_then(|v| v.strip_suffix(']'))
                        .ok_or_else(|| MapError::Yaml(format!("origin: `{value}` is not [x, y, yaw]")))?;
                    let v: Vec<f64> = inner.split(',').map(number).collect::<Result<_, _>>()?;
                    let [x, y, yaw] = v[..] else {
                        return Err(MapError::Yaml(format!("origin: {} values, it is [x, y, yaw]", v.len())));
                    };
                    origin = Some([x, y, yaw]);
                }
                "negate" => {
                    negate = match value {
                        "0" | "false" => false,
                        "1" | "true" => true,
                        _ => return Err(MapError::Yaml(format!("negate: `{value}` is not 0 or 1"))),
                    }
                }
                "occupied_thresh" => occupied_thresh = number(value)?,
                "free_thresh" => {
                    number(value)?;
                }
                "mode" if value == "trinary" => {}
                "mode" => return Err(MapError::Yaml(format!("mode: `{value}` is not read, only trinary"))),
                other => return Err(MapError::Yaml(format!("unknown key `{other}`"))),
            }
        }
        let image = image.ok_or_else(|| MapError::Yaml("no `image`".into()))?;
        let resolution = resolution
            .filter(|r| *r > 0.0)
            .ok_or_else(|| MapError::Yaml("`resolution` missing or not positive".into()))?;
        let origin = origin.ok_or_else(|| MapError::Yaml("no `origin`".into()))?;
        if origin[2] != 0.0 {
            return Err(MapError::Yaml(format!(
                "origin yaw {} is not 0: a rotated map is not read",
                origin[2]
            )));
        }
        if !(0.0..=1.0).contains(&occupied_thresh) {
            return Err(MapError::Yaml(format!(
                "occupied_thresh {occupied_thresh} is not in [0, 1]"
            )));
        }
        Ok(Self {
            image,
            resolution,
            origin,
            negate,
            occupied_thresh,
        })
    }
}

impl OccupancyGrid {
    /// A grid covering `origin` to `origin + size` (m) at `resolution`, with every cell that
    /// a box reaches into occupied.
    pub fn from_boxes(origin: [f64; 2], size: [f64; 2], resolution: f64, boxes: &[Box2]) -> Result<Self, MapError> {
        let (width, height) = ((size[0] / resolution).ceil(), (size[1] / resolution).ceil());
        if !(width >= 1.0 && height >= 1.0 && width <= MAX_SIDE as f64 && height <= MAX_SIDE as f64) {
            return Err(MapError::Size(width.max(0.0) as usize, height.max(0.0) as usize));
        }
        let (width, height) = (width as usize, height as usize);
        let mut occupied = vec![false; width * height];
        for b in boxes {
            for (ix, iy) in b.reached_cells(origin, resolution, (width, height)) {
                occupied[iy * width + ix] = true;
            }
        }
        Ok(Self {
            origin,
            resolution,
            width,
            height,
            occupied,
        })
    }

    /// The grid of a `map_server` map: its YAML's parameters and its image (binary P5 or
    /// plain P2 PGM, 8 bits). As `map_server` reads it, a pixel's occupancy is `(255 - p) /
    /// 255` (`p / 255` negated); above `occupied_thresh` the cell is occupied. The image's
    /// first row is the map's top.
    pub fn from_map_server(yaml: &MapYaml, pgm: &[u8]) -> Result<Self, MapError> {
        let (width, height, pixels) = parse_pgm(pgm)?;
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(MapError::Size(width, height));
        }
        let mut occupied = vec![false; width * height];
        for row in 0..height {
            for col in 0..width {
                let p = f64::from(pixels[row * width + col]) / 255.0;
                let occupancy = if yaml.negate { p } else { 1.0 - p };
                occupied[(height - 1 - row) * width + col] = occupancy > yaml.occupied_thresh;
            }
        }
        Ok(Self {
            origin: [yaml.origin[0], yaml.origin[1]],
            resolution: yaml.resolution,
            width,
            height,
            occupied,
        })
    }

    /// The centre of cell (`ix`, `iy`) in the world (m).
    pub fn center(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.origin[0] + (ix as f64 + 0.5) * self.resolution,
            self.origin[1] + (iy as f64 + 0.5) * self.resolution,
        ]
    }

    /// The occupied cells as boxes: each row's runs of consecutive occupied cells, one box
    /// each (a wall along a row is one box, not one per cell).
    pub fn runs(&self) -> Vec<Box2> {
        let mut boxes = Vec::new();
        for iy in 0..self.height {
            let row = &self.occupied[iy * self.width..(iy + 1) * self.width];
            let mut ix = 0;
            while ix < self.width {
                if !row[ix] {
                    ix += 1;
                    continue;
                }
                let first = ix;
                while ix < self.width && row[ix] {
                    ix += 1;
                }
                let (a, b) = (self.center(first, iy), self.center(ix - 1, iy));
                boxes.push(Box2 {
                    center: [(a[0] + b[0]) / 2.0, a[1]],
                    size: [(ix - first) as f64 * self.resolution, self.resolution],
                    yaw: 0.0,
                });
            }
        }
        boxes
    }
}

/// The width, height and 8-bit pixels of a P5 (binary) or P2 (plain) PGM.
fn parse_pgm(data: &[u8]) -> Result<(usize, usize, Vec<u8>), MapError> {
    let bad = |why: &str| MapError::Image(why.to_string());
    let mut at = 0;
    // The header's tokens, `#` comments skipped.
    let mut token = |data: &[u8]| -> Result<String, MapError> {
        loop {
            while at < data.len() && data[at].is_ascii_whitespace() {
                at += 1;
            }
            if at < data.len() && data[at] == b'#' {
                while at < data.len() && data[at] != b'\n' {
                    at += 1;
                }
                continue;
            }
            break;
        }
        let start = at;
        while at < data.len() && !data[at].is_ascii_whitespace() {
            at += 1;
        }
        if start == at {
            return Err(bad("the header ends early"));
        }
        Ok(String::from_utf8_lossy(&data[start..at]).into_owned())
    };
    let magic = token(data)?;
    let number = |t: String| t.parse::<usize>().map_err(|_| bad(&format!("`{t}` is not a size")));
    let width = number(token(data)?)?;
    let height = number(token(data)?)?;
    let max = number(token(data)?)?;
    if max == 0 || max > 255 {
        return Err(bad(&format!("maximum value {max}: only 8-bit images are read")));
    }
    let n = width.checked_mul(height).ok_or_else(|| bad("too large"))?;
    let scale = |v: usize| (v * 255 / max) as u8;
    match magic.as_str() {
        "P5" => {
            // One whitespace byte ends the header.
            let body = data
                .get(at + 1..at + 1 + n)
                .ok_or_else(|| bad("fewer pixels than its size"))?;
            Ok((
                width,
                height,
                body.iter().map(|&v| scale(usize::from(v).min(max))).collect(),
            ))
        }
        "P2" => {
            let text = String::from_utf8_lossy(&data[at..]);
            let pixels: Vec<u8> = text
                .split_ascii_whitespace()
                .take(n)
                .map(|t| {
                    t.parse::<usize>()
                        .ok()
                        .filter(|v| *v <= max)
                        .map(scale)
                        .ok_or_else(|| bad(&format!("pixel `{t}`")))
                })
                .collect::<Result<_, _>>()?;
            if pixels.len() < n {
                return Err(bad("fewer pixels than its size"));
            }
            Ok((width, height, pixels))
        }
        other => Err(bad(&format!("`{other}` is not P5 or P2"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "image: room.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    #[test]
    fn a_map_server_map_reads_with_its_top_row_first_and_bad_files_are_named() {
        let yaml = MapYaml::parse(YAML).unwrap();
        assert_eq!(yaml.image, "room.pgm");
        // 3 x 2: top row black (occupied), white, grey 205 (unknown: 0.196 occupancy, free);
        // bottom row white, black, white.
        let mut pgm = b"P5\n# a comment\n3 2\n255\n".to_vec();
        pgm.extend([0, 254, 205, 254, 0, 254]);
        let g = OccupancyGrid::from_map_server(&yaml, &pgm).unwrap();
        assert_eq!((g.width, g.height, g.origin, g.resolution), (3, 2, [-1.0, 2.0], 0.5));
        assert_eq!(g.occupied, vec![false, true, false, true, false, false]);
        // Its runs: one cell each, at the cells' centres.
        let centres: Vec<[f64; 2]> = g.runs().iter().map(|b| b.center).collect();
        assert_eq!(centres, vec![[-0.25, 2.25], [-0.75, 2.75]]);
        let plain = OccupancyGrid::from_map_server(&yaml, b"P2 3 2 255 0 254 205 254 0 254").unwrap();
        assert_eq!(plain, g);
        assert!(matches!(
            MapYaml::parse("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0.3]\n"),
            Err(MapError::Yaml(m)) if m.contains("yaw")
        ));
        assert!(matches!(MapYaml::parse("resolution: x\n"), Err(MapError::Yaml(m)) if m.contains("resolution")));
        assert!(matches!(
            OccupancyGrid::from_map_server(&yaml, b"P5 3 2 255\n\x00"),
            Err(MapError::Image(m)) if m.contains("fewer")
        ));
        assert!(matches!(
            OccupancyGrid::from_map_server(&yaml, b"P6 1 1 255\n\x00\x00\x00"),
            Err(MapError::Image(_))
        ));
    }

    #[test]
    fn a_box_occupies_the_cells_it_reaches_into() {
        let b = Box2 {
            center: [1.0, 1.0],
            size: [0.5, 0.5],
            yaw: 0.0,
        };
        let g = OccupancyGrid::from_boxes([0.0, 0.0], [2.0, 2.0], 0.25, &[b]).unwrap();
        // The box spans 0.75..1.25 on both axes: cells 3 and 4.
        let occupied: Vec<(usize, usize)> = (0..64).filter(|&i| g.occupied[i]).map(|i| (i % 8, i / 8)).collect();
        assert_eq!(occupied, vec![(3, 3), (4, 3), (3, 4), (4, 4)]);
        // Two runs of two cells, 0.75 to 1.25 each.
        let runs = g.runs();
        assert_eq!(runs.len(), 2);
        assert!(runs
            .iter()
            .all(|r| (r.center[0] - 1.0).abs() < 1e-12 && (r.size[0] - 0.5).abs() < 1e-12));
    }
}
