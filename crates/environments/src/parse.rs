//! Reading and writing maps (MovingAI `.map` and a plain ASCII form) and MovingAI `.scen` files.

use std::path::{Path, PathBuf};

use crate::{Cell, Grid, MapError};

/// Maps larger than this many cells are refused: they would not fit a Q table in memory, and a
/// header claiming more is far likelier to be a typo or garbage than a real map.
pub(crate) const MAX_CELLS: usize = 1 << 26;

/// Reads a map file, MovingAI (`type ...` header) or plain ASCII (rows of cells, nothing else).
pub fn load_map(path: &Path) -> Result<Grid, MapError> {
    parse_map(&read(path)?, path)
}

/// Parses map text; `source` names it in errors. MovingAI when the first line starts with
/// `type`, else the ASCII form: equal-length rows of `.` (free) and `#` or `@` (blocked).
/// Both accept the MovingAI cell set: `.`, `G`, `S` passable; `@`, `O`, `T`, `W` blocked.
pub fn parse_map(text: &str, source: &Path) -> Result<Grid, MapError> {
    let lines: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
    if lines.first().is_some_and(|l| l.starts_with("type")) {
        parse_movingai(&lines, source)
    } else {
        parse_ascii(&lines, source)
    }
}

fn parse_movingai(lines: &[&str], source: &Path) -> Result<Grid, MapError> {
    let syntax = |line: usize, problem: String| MapError::Syntax {
        path: source.to_path_buf(),
        line,
        problem,
    };
    let header_value = |index: usize, key: &str| -> Result<&str, MapError> {
        let line = lines.get(index).copied().unwrap_or("");
        match line.split_once(char::is_whitespace) {
            Some((k, v)) if k == key && !v.trim().is_empty() => Ok(v.trim()),
            _ => Err(syntax(
                index + 1,
                format!("expected `{key} <value>`, found {line:?}"),
            )),
        }
    };
    let kind = header_value(0, "type")?;
    if kind != "octile" {
        return Err(syntax(
            1,
            format!("unsupported map type {kind:?}, expected octile"),
        ));
    }
    let dimension = |index: usize, key: &str| -> Result<usize, MapError> {
        let value = header_value(index, key)?;
        match value.parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(syntax(
                index + 1,
                format!("{key} must be a positive integer, found {value:?}"),
            )),
        }
    };
    let height = dimension(1, "height")?;
    let width = dimension(2, "width")?;
    if lines.get(3).map(|l| l.trim()) != Some("map") {
        return Err(syntax(4, "expected the line `map`".to_string()));
    }
    check_size(width, height, source)?;
    let rows = trim_trailing_blank(&lines[4..]);
    if rows.len() != height {
        return Err(MapError::Invalid {
            path: source.to_path_buf(),
            problem: format!(
                "header says height {height} but {} map rows follow",
                rows.len()
            ),
        });
    }
    parse_rows(rows, width, 5, source)
}

fn parse_ascii(lines: &[&str], source: &Path) -> Result<Grid, MapError> {
    let rows = trim_trailing_blank(lines);
    let Some(first) = rows.first() else {
        return Err(MapError::Invalid {
            path: source.to_path_buf(),
            problem: "the map is empty".to_string(),
        });
    };
    let width = first.chars().count();
    check_size(width, rows.len(), source)?;
    parse_rows(rows, width, 1, source)
}

fn trim_trailing_blank<'a, 'b>(lines: &'b [&'a str]) -> &'b [&'a str] {
    let end = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    &lines[..end]
}

fn check_size(width: usize, height: usize, source: &Path) -> Result<(), MapError> {
    if width == 0 || height == 0 || width.saturating_mul(height) > MAX_CELLS {
        return Err(MapError::Invalid {
            path: source.to_path_buf(),
            problem: format!(
                "a {width}x{height} map is outside the supported 1..={MAX_CELLS} cells"
            ),
        });
    }
    Ok(())
}

fn parse_rows(
    rows: &[&str],
    width: usize,
    first_line: usize,
    source: &Path,
) -> Result<Grid, MapError> {
    let mut blocked = Vec::with_capacity(width * rows.len());
    for (offset, row) in rows.iter().enumerate() {
        let line = first_line + offset;
        let syntax = |problem: String| MapError::Syntax {
            path: source.to_path_buf(),
            line,
            problem,
        };
        let length = row.chars().count();
        if length != width {
            return Err(syntax(format!("row has {length} cells, expected {width}")));
        }
        for (column, ch) in row.chars().enumerate() {
            blocked.push(match ch {
                '.' | 'G' | 'S' => false,
                '@' | 'O' | 'T' | 'W' | '#' => true,
                other => {
                    return Err(syntax(format!(
                        "unknown cell character {other:?} in column {column}"
                    )));
                }
            });
        }
    }
    Ok(Grid::from_blocked(width, rows.len(), blocked))
}

/// Writes a grid in MovingAI format (`.` free, `@` blocked); [`parse_map`] reads it back.
pub fn to_movingai(grid: &Grid) -> String {
    let mut out = format!(
        "type octile\nheight {}\nwidth {}\nmap\n",
        grid.height(),
        grid.width()
    );
    for y in 0..grid.height() {
        out.extend((0..grid.width()).map(|x| {
            if grid.is_free(Cell::new(x, y)) {
                '.'
            } else {
                '@'
            }
        }));
        out.push('\n');
    }
    out
}

/// One line of a MovingAI scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The difficulty bucket.
    pub bucket: u32,
    /// The map file name the scenario refers to.
    pub map: String,
    /// Map width the scenario expects.
    pub width: usize,
    /// Map height the scenario expects.
    pub height: usize,
    /// Start cell.
    pub start: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// The optimal 8-connected length (diagonals √2, no corner cutting).
    pub optimal_length: f64,
}

/// Reads a `.scen` file.
pub fn load_scenarios(path: &Path) -> Result<Vec<Scenario>, MapError> {
    parse_scenarios(&read(path)?, path)
}

/// Parses `.scen` text: an optional `version` line, then
/// `bucket map width height start_x start_y goal_x goal_y optimal_length` per line.
pub fn parse_scenarios(text: &str, source: &Path) -> Result<Vec<Scenario>, MapError> {
    let mut scenarios = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || (index == 0 && line.starts_with("version")) {
            continue;
        }
        let syntax = |problem: String| MapError::Syntax {
            path: source.to_path_buf(),
            line: index + 1,
            problem,
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        let [bucket, map, width, height, sx, sy, gx, gy, optimal] = fields[..] else {
            return Err(syntax(format!(
                "expected 9 fields (bucket map width height sx sy gx gy optimal), found {}",
                fields.len()
            )));
        };
        let int = |name: &str, value: &str| {
            value.parse::<usize>().map_err(|_| {
                syntax(format!(
                    "{name} must be a non-negative integer, found {value:?}"
                ))
            })
        };
        let optimal_length = match optimal.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => v,
            _ => {
                return Err(syntax(format!(
                    "optimal length must be a non-negative number, found {optimal:?}"
                )));
            }
        };
        scenarios.push(Scenario {
            bucket: int("bucket", bucket)? as u32,
            map: map.to_string(),
            width: int("width", width)?,
            height: int("height", height)?,
            start: Cell::new(int("start x", sx)?, int("start y", sy)?),
            goal: Cell::new(int("goal x", gx)?, int("goal y", gy)?),
            optimal_length,
        });
    }
    Ok(scenarios)
}

fn read(path: &Path) -> Result<String, MapError> {
    let bytes = std::fs::read(path).map_err(|source| MapError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|e| MapError::Invalid {
        path: PathBuf::from(path),
        problem: format!(
            "not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn src() -> &'static Path {
        Path::new("t.map")
    }

    #[test]
    fn movingai_round_trips() {
        let text = "type octile\nheight 2\nwidth 3\nmap\n.@.\nT..\n";
        let grid = parse_map(text, src()).unwrap();
        assert_eq!((grid.width(), grid.height(), grid.n_free()), (3, 2, 4));
        assert!(!grid.is_free(Cell::new(1, 0)));
        assert!(!grid.is_free(Cell::new(0, 1)));
        assert_eq!(
            to_movingai(&grid),
            "type octile\nheight 2\nwidth 3\nmap\n.@.\n@..\n"
        );
        assert_eq!(parse_map(&to_movingai(&grid), src()).unwrap(), grid);
    }

    #[test]
    fn ascii_form_parses_like_movingai() {
        let ascii = parse_map("..#\n#..\n", src()).unwrap();
        let movingai = parse_map("type octile\nheight 2\nwidth 3\nmap\n..@\n@..\n", src()).unwrap();
        assert_eq!(ascii, movingai);
    }

    fn error_of(text: &str) -> String {
        parse_map(text, src()).unwrap_err().to_string()
    }

    #[test]
    fn bad_maps_name_file_and_line() {
        assert_eq!(
            error_of("type octile\nheight x\nwidth 3\nmap\n"),
            "t.map:2: height must be a positive integer, found \"x\""
        );
        assert_eq!(
            error_of("type octile\nheight 1\nwidth 3\nmap\n..\n"),
            "t.map:5: row has 2 cells, expected 3"
        );
        assert_eq!(
            error_of("type octile\nheight 1\nwidth 3\nmap\n.?.\n"),
            "t.map:5: unknown cell character '?' in column 1"
        );
        assert_eq!(
            error_of("type octile\nheight 2\nwidth 3\nmap\n...\n"),
            "t.map: header says height 2 but 1 map rows follow"
        );
        assert_eq!(
            error_of("type octile\nwidth 3\nheight 2\nmap\n"),
            "t.map:2: expected `height <value>`, found \"width 3\""
        );
        assert_eq!(error_of(""), "t.map: the map is empty");
        assert!(
            error_of("type octile\nheight 100000\nwidth 100000\nmap\n")
                .contains("outside the supported")
        );
    }

    #[test]
    fn scenarios_parse_and_reject_short_lines() {
        let text = "version 1\n0\tm.map\t32\t32\t5\t16\t31\t24\t36.5\n";
        let scen = parse_scenarios(text, Path::new("s.scen")).unwrap();
        assert_eq!(scen.len(), 1);
        assert_eq!(scen[0].start, Cell::new(5, 16));
        assert_eq!(scen[0].goal, Cell::new(31, 24));
        assert_eq!(scen[0].optimal_length, 36.5);
        let err = parse_scenarios("version 1\n0 m.map 32\n", Path::new("s.scen")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "s.scen:2: expected 9 fields (bucket map width height sx sy gx gy optimal), found 3"
        );
    }
}
