//! Waypoint paths: the built-in examples, reading CSV or JSON files, and the validity rules
//! every mission must meet (shared with the daemon's API).

use crate::control::Point;

/// Largest coordinate magnitude accepted, mm (100 m).
pub const MAX_COORDINATE_MM: f64 = 100_000.0;

/// Why a waypoint list is not a valid mission.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// Fewer than two waypoints.
    #[error("a path needs at least 2 waypoints (the start and a target), got {count}")]
    TooFew {
        /// Waypoints given.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("waypoint {index}: coordinate is not a finite number")]
    NotFinite {
        /// Index of the waypoint.
        index: usize,
    },
    /// A coordinate exceeds [`MAX_COORDINATE_MM`].
    #[error("waypoint {index}: ({x}, {y}) is beyond ±{max} mm", max = MAX_COORDINATE_MM)]
    OutOfRange {
        /// Index of the waypoint.
        index: usize,
        /// X, mm.
        x: f64,
        /// Y, mm.
        y: f64,
    },
    /// Two consecutive waypoints are the same point.
    #[error("waypoint {index} repeats waypoint {previous} at ({x}, {y})", previous = index - 1)]
    Duplicate {
        /// Index of the second of the two.
        index: usize,
        /// X, mm.
        x: f64,
        /// Y, mm.
        y: f64,
    },
}

impl PathError {
    /// Index of the offending waypoint, if the error concerns one.
    pub fn index(&self) -> Option<usize> {
        match self {
            Self::TooFew { .. } => None,
            Self::NotFinite { index }
            | Self::OutOfRange { index, .. }
            | Self::Duplicate { index, .. } => Some(*index),
        }
    }
}

/// Checks a mission: at least two waypoints, all finite and within range, no two consecutive
/// ones equal once rounded to the wire's `f32` (what the robot receives).
pub fn validate_path(points: &[Point]) -> Result<(), PathError> {
    if points.len() < 2 {
        return Err(PathError::TooFew {
            count: points.len(),
        });
    }
    for (index, p) in points.iter().enumerate() {
        if !p.x.is_finite() || !p.y.is_finite() {
            return Err(PathError::NotFinite { index });
        }
        if p.x.abs() > MAX_COORDINATE_MM || p.y.abs() > MAX_COORDINATE_MM {
            return Err(PathError::OutOfRange {
                index,
                x: p.x,
                y: p.y,
            });
        }
        if index > 0 && wire(&points[index - 1]) == wire(p) {
            return Err(PathError::Duplicate {
                index,
                x: p.x,
                y: p.y,
            });
        }
    }
    Ok(())
}

/// A point as the wire carries it.
fn wire(p: &Point) -> (f32, f32) {
    (p.x as f32, p.y as f32)
}

fn points(coords: &[(f64, f64)]) -> Vec<Point> {
    coords.iter().map(|&(x, y)| Point { x, y }).collect()
}

/// The paper's closed rectangle: (200,200) (600,200) (600,500) (200,500) and back to (200,200).
pub fn rectangle() -> Vec<Point> {
    points(&[
        (200.0, 200.0),
        (600.0, 200.0),
        (600.0, 500.0),
        (200.0, 500.0),
        (200.0, 200.0),
    ])
}

/// Our closed isosceles trapezoid (the paper does not give its size): base (200,200)–(800,200),
/// top (650,500)–(350,500), legs of 335 mm at 63.4°, and back to the start.
pub fn trapezoid() -> Vec<Point> {
    points(&[
        (200.0, 200.0),
        (800.0, 200.0),
        (650.0, 500.0),
        (350.0, 500.0),
        (200.0, 200.0),
    ])
}

/// Why a path file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum PathFileError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// File name.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The content is not the expected format.
    #[error("{path}: {source}")]
    Format {
        /// File name.
        path: String,
        /// What is wrong, with the line where it applies.
        source: FormatError,
    },
    /// The waypoints are not a valid path.
    #[error("{path}")]
    Invalid {
        /// File name.
        path: String,
        /// The rule broken.
        source: PathError,
    },
}

/// Why a CSV or JSON path does not parse; CSV errors name the line (1-based).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormatError {
    /// There is no header line.
    #[error("empty file: expected the header `x,y`")]
    Empty,
    /// The first line is not the `x,y` header.
    #[error("line {line}: expected the header `x,y`, found `{found}`")]
    Header {
        /// Line number.
        line: usize,
        /// What the line holds.
        found: String,
    },
    /// A line has another number of fields than two.
    #[error("line {line}: expected 2 fields `x,y`, found {count}")]
    Fields {
        /// Line number.
        line: usize,
        /// Fields found.
        count: usize,
    },
    /// A field is not a number.
    #[error("line {line}: {field} `{text}` is not a number")]
    NotANumber {
        /// Line number.
        line: usize,
        /// `x` or `y`.
        field: &'static str,
        /// The field's text.
        text: String,
    },
    /// The JSON is malformed or not `{"waypoints":[..]}`.
    #[error("{0}")]
    Json(String),
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonPath {
    waypoints: Vec<Point>,
}

/// Parses CSV with an `x,y` header (millimetres), one waypoint per line.
pub fn parse_csv(text: &str) -> Result<Vec<Point>, FormatError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, header)) if header.split(',').map(str::trim).eq(["x", "y"]) => {}
        Some((n, header)) => {
            return Err(FormatError::Header {
                line: n + 1,
                found: header.to_string(),
            });
        }
        None => return Err(FormatError::Empty),
    }
    lines
        .map(|(n, line)| {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let [x, y] = fields[..] else {
                return Err(FormatError::Fields {
                    line: n + 1,
                    count: fields.len(),
                });
            };
            let parse = |text: &str, field: &'static str| {
                text.parse::<f64>().map_err(|_| FormatError::NotANumber {
                    line: n + 1,
                    field,
                    text: text.to_string(),
                })
            };
            Ok(Point {
                x: parse(x, "x")?,
                y: parse(y, "y")?,
            })
        })
        .collect()
}

/// Parses `{"waypoints":[{"x":..,"y":..},..]}`.
pub fn parse_json(text: &str) -> Result<Vec<Point>, FormatError> {
    serde_json::from_str::<JsonPath>(text)
        .map(|p| p.waypoints)
        .map_err(|e| FormatError::Json(e.to_string()))
}

/// Reads a path: `rectangle`, `trapezoid`, or a CSV or JSON file (JSON if it starts with `{`).
pub fn load(spec: &str) -> Result<Vec<Point>, PathFileError> {
    let points = match spec {
        "rectangle" => rectangle(),
        "trapezoid" => trapezoid(),
        path => {
            let text = std::fs::read_to_string(path).map_err(|source| PathFileError::Io {
                path: path.into(),
                source,
            })?;
            let parsed = if text.trim_start().starts_with('{') {
                parse_json(&text)
            } else {
                parse_csv(&text)
            };
            parsed.map_err(|source| PathFileError::Format {
                path: path.into(),
                source,
            })?
        }
    };
    validate_path(&points).map_err(|source| PathFileError::Invalid {
        path: spec.into(),
        source,
    })?;
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_paths_are_valid_and_closed() {
        for path in [rectangle(), trapezoid()] {
            validate_path(&path).unwrap();
            assert_eq!(path.first(), path.last());
        }
    }

    #[test]
    fn points_equal_once_rounded_to_the_wire_f32_are_duplicates() {
        let path = points(&[(200.0, 200.0), (200.000001, 200.0), (400.0, 200.0)]);
        assert!(matches!(
            validate_path(&path),
            Err(PathError::Duplicate { index: 1, .. })
        ));
        let apart = points(&[(200.0, 200.0), (200.0001, 200.0)]);
        validate_path(&apart).unwrap();
    }

    #[test]
    fn validation_names_the_offending_waypoint() {
        let p = |x, y| Point { x, y };
        assert_eq!(
            validate_path(&[p(0.0, 0.0)]),
            Err(PathError::TooFew { count: 1 })
        );
        assert_eq!(
            validate_path(&[p(0.0, 0.0), p(f64::NAN, 1.0)]),
            Err(PathError::NotFinite { index: 1 })
        );
        let dup = validate_path(&[p(0.0, 0.0), p(1.0, 1.0), p(1.0, 1.0)]).unwrap_err();
        assert_eq!(dup.index(), Some(2));
        assert_eq!(dup.to_string(), "waypoint 2 repeats waypoint 1 at (1, 1)");
        assert!(matches!(
            validate_path(&[p(0.0, 0.0), p(2e5, 0.0)]),
            Err(PathError::OutOfRange { index: 1, .. })
        ));
    }

    #[test]
    fn csv_and_json_parse_with_line_numbers_in_errors() {
        assert_eq!(
            parse_csv("x,y\n1,2\n3.5, 4\n").unwrap(),
            vec![Point { x: 1.0, y: 2.0 }, Point { x: 3.5, y: 4.0 }]
        );
        assert_eq!(
            parse_csv("x,y\n1,2\n3,abc\n").unwrap_err().to_string(),
            "line 3: y `abc` is not a number"
        );
        assert!(matches!(
            parse_csv("a,b\n"),
            Err(FormatError::Header { line: 1, .. })
        ));
        assert_eq!(parse_csv(""), Err(FormatError::Empty));
        assert_eq!(
            parse_csv("x,y\n1,2,3\n"),
            Err(FormatError::Fields { line: 2, count: 3 })
        );
        assert_eq!(
            parse_json(r#"{"waypoints":[{"x":1,"y":2}]}"#).unwrap(),
            vec![Point { x: 1.0, y: 2.0 }]
        );
        assert!(parse_json(r#"{"points":[]}"#).is_err());
    }
}
