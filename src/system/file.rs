//! A system as files: `system.yaml` (coordinates, controls, image, objects,
//! data distribution, control task) next to the MJCF model it names
//! (docs/systems.md). Parsed and checked here; the MJCF itself is checked
//! against the description when a simulator loads it (`src/sim/`).
use super::{
    Anchor, ControlDefaults, CoordKind, Coordinate, ImageSpec, ObjectSpec, Style, SystemKind,
    SystemSpec,
};
use crate::error::{Error, Result};
use std::path::Path;

/// `system.yaml` as written.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SystemFile {
    model: String,
    coordinates: Vec<CoordinateFile>,
    controls: ControlsFile,
    image: ImageFile,
    objects: Vec<ObjectFile>,
    initial_state: Vec<[f64; 2]>,
    reject_beyond: Vec<Option<f64>>,
    task: TaskFile,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CoordinateFile {
    name: String,
    kind: CoordKind,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlsFile {
    names: Vec<String>,
    limit: f64,
    data_set: Vec<Vec<f64>>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ImageFile {
    channels: usize,
    height: usize,
    width: usize,
    view_m: f64,
    #[serde(default = "one")]
    supersample: usize,
    #[serde(default)]
    style: Style,
}

fn one() -> usize {
    1
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    geom: String,
    group: usize,
    channel: usize,
    coordinate: usize,
    anchor: AnchorFile,
}

/// `centre`, `{track: j}` or `{link_end: j}`.
#[derive(Debug, serde::Deserialize)]
#[serde(untagged)]
enum AnchorFile {
    Named(String),
    Track { track: usize },
    LinkEnd { link_end: usize },
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskFile {
    start: Vec<f64>,
    goal: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
}

/// A system's folder read from disk: `dir/system.yaml` and the MJCF it names.
pub fn load_dir(dir: &Path, name: &str, kind: SystemKind) -> Result<SystemSpec> {
    let file = dir.join("system.yaml");
    let yaml = std::fs::read_to_string(&file)
        .map_err(|e| Error::invalid(file.display().to_string(), format!("cannot read it: {e}")))?;
    let model: SystemFile = parse_yaml(&file, &yaml)?;
    let mjcf_path = dir.join(&model.model);
    let mjcf = std::fs::read_to_string(&mjcf_path).map_err(|e| {
        Error::invalid(
            format!("{}: model", file.display()),
            format!("cannot read {}: {e}", mjcf_path.display()),
        )
    })?;
    build(&file, name, kind, model, leak_str(mjcf))
}

/// A system from the text of its `system.yaml` (`file` names it in errors)
/// and of its MJCF.
pub fn parse(
    file: &Path,
    yaml: &str,
    name: &str,
    kind: SystemKind,
    mjcf: &'static str,
) -> Result<SystemSpec> {
    build(file, name, kind, parse_yaml(file, yaml)?, mjcf)
}

fn parse_yaml(file: &Path, yaml: &str) -> Result<SystemFile> {
    serde_yaml::from_str(yaml).map_err(|e| {
        let at = e
            .location()
            .map(|l| format!("line {}: ", l.line()))
            .unwrap_or_default();
        Error::invalid(file.display().to_string(), format!("{at}{e}"))
    })
}

fn leak_str(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

fn leak_slice<T>(v: Vec<T>) -> &'static [T] {
    Box::leak(v.into_boxed_slice())
}

/// Checks the description and turns it into a spec; every error names the
/// file and the key. Strings and lists are leaked: a system is described
/// once per process and then shared like the built-in tables.
fn build(
    file: &Path,
    name: &str,
    kind: SystemKind,
    f: SystemFile,
    mjcf: &'static str,
) -> Result<SystemSpec> {
    let bad = |key: &str, why: String| Error::invalid(format!("{}: {key}", file.display()), why);
    let n = f.coordinates.len();
    if n == 0 {
        return Err(bad(
            "coordinates",
            "a system needs at least one coordinate".into(),
        ));
    }
    for (i, c) in f.coordinates.iter().enumerate() {
        if c.name.is_empty() || f.coordinates[..i].iter().any(|d| d.name == c.name) {
            return Err(bad(
                &format!("coordinates[{i}].name"),
                format!("'{}' is empty or given twice", c.name),
            ));
        }
    }
    let m = f.controls.names.len();
    if m == 0 {
        return Err(bad(
            "controls.names",
            "a system needs at least one control input".into(),
        ));
    }
    let limit = f.controls.limit;
    if !(limit.is_finite() && limit > 0.0) {
        return Err(bad(
            "controls.limit",
            format!("{limit} is not a positive number"),
        ));
    }
    if f.controls.data_set.is_empty() {
        return Err(bad(
            "controls.data_set",
            "list at least one constant control".into(),
        ));
    }
    for (i, u) in f.controls.data_set.iter().enumerate() {
        if u.len() != m || u.iter().any(|x| !x.is_finite() || x.abs() > limit) {
            return Err(bad(
                &format!("controls.data_set[{i}]"),
                format!("{u:?} is not {m} finite values within +-{limit}"),
            ));
        }
    }
    let im = &f.image;
    if im.channels == 0 || im.height == 0 || im.width == 0 || im.supersample == 0 {
        return Err(bad(
            "image",
            "channels, height, width and supersample must be positive".into(),
        ));
    }
    if im.style == Style::Shaded && im.channels != 3 {
        return Err(bad(
            "image.channels",
            format!("{}: shaded frames are RGB, so 3 channels", im.channels),
        ));
    }
    if !(im.view_m.is_finite() && im.view_m > 0.0) {
        return Err(bad(
            "image.view_m",
            format!("{} is not a positive size in metres", im.view_m),
        ));
    }
    let state = 2 * n;
    if f.initial_state.len() != state {
        return Err(bad(
            "initial_state",
            format!(
                "needs {state} ranges (one per entry of [q, qdot]), got {}",
                f.initial_state.len()
            ),
        ));
    }
    for (i, [lo, hi]) in f.initial_state.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(bad(
                &format!("initial_state[{i}]"),
                format!("[{lo}, {hi}] is not a range"),
            ));
        }
    }
    if f.reject_beyond.len() != state {
        return Err(bad(
            "reject_beyond",
            format!(
                "needs {state} entries (a bound or null per entry of [q, qdot]), got {}",
                f.reject_beyond.len()
            ),
        ));
    }
    if let Some(i) = f
        .reject_beyond
        .iter()
        .position(|b| b.is_some_and(|b| b.is_nan() || b <= 0.0))
    {
        return Err(bad(
            &format!("reject_beyond[{i}]"),
            "a bound must be positive (or null)".into(),
        ));
    }
    let t = &f.task;
    for (key, v, len) in [
        ("task.start", &t.start, state),
        ("task.goal", &t.goal, n),
        ("task.kp", &t.kp, n),
        ("task.kd", &t.kd, n),
    ] {
        if v.len() != len {
            return Err(bad(key, format!("needs {len} values, got {}", v.len())));
        }
        super::check_finite(&format!("{}: {key}", file.display()), v)?;
    }
    let mut anchors = Vec::with_capacity(f.objects.len());
    for (k, o) in f.objects.iter().enumerate() {
        anchors.push(match &o.anchor {
            AnchorFile::Named(s) if s == "centre" => Anchor::Centre,
            AnchorFile::Named(s) => {
                return Err(bad(
                    &format!("objects[{k}].anchor"),
                    format!("'{s}' is not an anchor (centre, {{track: j}} or {{link_end: j}})"),
                ))
            }
            AnchorFile::Track { track } => Anchor::Track(*track),
            AnchorFile::LinkEnd { link_end } => Anchor::LinkEnd(*link_end),
        });
    }
    let coordinates = leak_slice(
        f.coordinates
            .into_iter()
            .map(|c| Coordinate {
                name: leak_str(c.name),
                kind: c.kind,
            })
            .collect(),
    );
    let objects = leak_slice(
        f.objects
            .into_iter()
            .zip(anchors)
            .map(|(o, anchor)| ObjectSpec {
                name: leak_str(o.geom),
                geom_group: o.group,
                channel: o.channel,
                coordinate: o.coordinate,
                anchor,
            })
            .collect(),
    );
    let spec = SystemSpec {
        kind,
        name: leak_str(name.to_string()),
        mjcf,
        coordinates,
        control_names: leak_slice(f.controls.names.into_iter().map(leak_str).collect()),
        control_limit: limit,
        control_set: leak_slice(f.controls.data_set.into_iter().map(leak_slice).collect()),
        image: ImageSpec {
            channels: im.channels,
            height: im.height,
            width: im.width,
            view_m: im.view_m,
            supersample: im.supersample,
            style: im.style,
        },
        objects,
        initial_ranges: leak_slice(f.initial_state.into_iter().map(|[a, b]| (a, b)).collect()),
        state_bounds: leak_slice(f.reject_beyond),
        control: ControlDefaults {
            start: leak_slice(t.start.clone()),
            goal: leak_slice(t.goal.clone()),
            kp: leak_slice(t.kp.clone()),
            kd: leak_slice(t.kd.clone()),
        },
    };
    spec.check_objects().map_err(|why| bad("objects", why))?;
    Ok(spec)
}
