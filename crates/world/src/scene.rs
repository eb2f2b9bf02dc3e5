//! Scene files: the room, its furniture, the objects (one of them the
//! target), the robot's waypoints/lifts/heads and the planner overrides.
//!
//! A file is parsed with serde (`deny_unknown_fields`) and then validated; any
//! problem is refused with the file, line and field named. See
//! `scenarios/*.toml` for examples and MODEL.md section 8 for the intent.

use crate::furniture::{Furniture, FurnitureKind, SupportSurface};
use crate::geometry::OBox;
use crate::limits::{self, LimitError};
use crate::robot::{ArmSpec, CameraSpec, Config, Head, RobotModel, Waypoint};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use serde::Deserialize;
use toml::Spanned;

/// Radius of the robot base footprint used to check waypoints (m); Fetch's base is 0.28 m in radius,
/// we allow the base to brush furniture edges a little.
pub const ROBOT_RADIUS: f32 = 0.25;
/// How far (m) an object may sit from a support surface and still count as resting on it.
pub const SUPPORT_TOL: f32 = 0.01;
/// Interpenetration (m) tolerated between boxes before they count as intersecting.
pub const OVERLAP_TOL: f32 = 0.001;

/// Why a scene was refused.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema (unknown key, wrong type).
    #[error("{file}:{line}: {field}: {message}")]
    Parse {
        file: String,
        line: usize,
        field: String,
        message: String,
    },
    /// The TOML parsed but describes an impossible or unfair scene.
    #[error("{file}:{line}: {field}: {message}")]
    Invalid {
        file: String,
        line: usize,
        field: String,
        message: String,
    },
    #[error("unknown built-in scene `{name}` (known: {known})")]
    UnknownBuiltin { name: String, known: String },
    /// The file is larger than [`limits::MAX_SCENE_BYTES`]; nothing past the
    /// limit was read (so `/dev/zero` is refused at once).
    #[error("{file}: more than {limit} bytes: scene files are at most 1 MiB")]
    TooLarge { file: String, limit: u64 },
}

impl SceneError {
    /// The line the error points at (1-based), 0 when it has none.
    pub fn line(&self) -> usize {
        match self {
            SceneError::Parse { line, .. } | SceneError::Invalid { line, .. } => *line,
            _ => 0,
        }
    }

    /// The field the error names, empty when it has none.
    pub fn field(&self) -> &str {
        match self {
            SceneError::Parse { field, .. } | SceneError::Invalid { field, .. } => field,
            _ => "",
        }
    }
}

/// Reward overrides a scene may set; `None` keeps the search crate's default (MODEL.md section 3).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardOverrides {
    pub r_max: Option<f64>,
    pub r_min: Option<f64>,
    pub r_wrong: Option<f64>,
    pub gamma: Option<f64>,
    pub n_odds: Option<usize>,
    pub c_t: Option<f64>,
    pub c_d: Option<f64>,
    pub max_steps: Option<usize>,
}

/// Solver overrides a scene may set; `None` keeps the search crate's default.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverOverrides {
    pub sims: Option<usize>,
    pub time_ms: Option<u64>,
    pub exploration: Option<f64>,
    pub c_b: Option<f64>,
    pub particles: Option<usize>,
    pub grid_resolution: Option<f64>,
    /// Memory budget of the search trees, MiB.
    pub memory_mib: Option<u64>,
}

/// The floor rectangle (axis-aligned) and wall height.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Room {
    pub min: Point2<f32>,
    pub max: Point2<f32>,
    pub height: f32,
}

impl Room {
    /// Whether (x, y) lies inside the floor rectangle shrunk by `margin`.
    pub fn contains_xy(&self, x: f32, y: f32, margin: f32) -> bool {
        x >= self.min.x + margin
            && x <= self.max.x - margin
            && y >= self.min.y + margin
            && y <= self.max.y - margin
    }
}

/// An object standing in the scene (unknown to the robot at the start).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    pub name: String,
    pub class: String,
    pub obox: OBox,
    /// Seeds the object's procedural texture (what feature matching recognises).
    pub texture_seed: u64,
    /// True move-ability probability in `[0, 1]`.
    pub movable: f32,
    pub is_target: bool,
    /// Index into [`Scene::surfaces`] of the surface it stands on.
    pub surface: usize,
}

/// A validated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    pub description: String,
    /// Where it came from (file path or `builtin:NAME`), for messages.
    pub origin: String,
    pub room: Room,
    pub furniture: Vec<Furniture>,
    /// All support surfaces, furniture by furniture, in file order.
    pub surfaces: Vec<SupportSurface>,
    pub objects: Vec<SceneObject>,
    /// Index of the target in `objects`.
    pub target: usize,
    pub target_class: String,
    /// The target's nominal size as the user gives it (the class catalogue's,
    /// [`crate::classes`], unless `[target] size` states one): the guess
    /// object's size. Never read from the target instance.
    pub target_size: Vector3<f32>,
    /// Relative tolerance on [`Scene::target_size`].
    pub target_tolerance: f32,
    /// Reference photographs of the target as written in `[target] images`
    /// (see [`Scene::target_image_paths`]); empty: the perception renders its
    /// own in a studio.
    pub target_images: Vec<String>,
    pub robot: RobotModel,
    pub reward: RewardOverrides,
    pub solver: SolverOverrides,
}

// ---------------------------------------------------------------- raw schema

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    name: Option<String>,
    description: Option<String>,
    room: RawRoom,
    #[serde(default)]
    furniture: Vec<RawFurniture>,
    #[serde(default)]
    objects: Vec<RawObject>,
    robot: Spanned<RawRobot>,
    target: Spanned<RawTarget>,
    reward: Option<Spanned<RawReward>>,
    solver: Option<Spanned<RawSolver>>,
}

/// `[reward]` as written, with the span of every key so that a refused value
/// is reported on its own line; checked into [`RewardOverrides`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReward {
    r_max: Option<Spanned<f64>>,
    r_min: Option<Spanned<f64>>,
    r_wrong: Option<Spanned<f64>>,
    gamma: Option<Spanned<f64>>,
    n_odds: Option<Spanned<u64>>,
    c_t: Option<Spanned<f64>>,
    c_d: Option<Spanned<f64>>,
    max_steps: Option<Spanned<u64>>,
}

/// `[solver]` as written (see [`RawReward`]); checked into [`SolverOverrides`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSolver {
    sims: Option<Spanned<u64>>,
    time_ms: Option<Spanned<u64>>,
    exploration: Option<Spanned<f64>>,
    c_b: Option<Spanned<f64>>,
    particles: Option<Spanned<u64>>,
    grid_resolution: Option<Spanned<f64>>,
    memory_mib: Option<Spanned<u64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoom {
    size: Spanned<[f32; 2]>,
    origin: Option<Spanned<[f32; 2]>>,
    height: Option<Spanned<f32>>,
}

#[derive(Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
enum RawKind {
    Table,
    Shelf,
    Cabinet,
    Bed,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFurniture {
    name: Spanned<String>,
    kind: RawKind,
    pose: Spanned<[f32; 3]>,
    size: Spanned<[f32; 3]>,
    boards: Option<Spanned<Vec<f32>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    name: Spanned<String>,
    class: Spanned<String>,
    size: Spanned<[f32; 3]>,
    on: Option<Spanned<String>>,
    at: Option<Spanned<[f32; 2]>>,
    position: Option<Spanned<[f32; 3]>>,
    yaw: Option<Spanned<f32>>,
    texture_seed: Option<u64>,
    movable: Option<Spanned<f32>>,
    target: Option<Spanned<bool>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    waypoints: Spanned<Vec<[f32; 3]>>,
    lifts: Option<Spanned<Vec<f32>>>,
    heads: Option<Spanned<Vec<[f32; 2]>>>,
    start: Option<RawStart>,
    camera: Option<RawCamera>,
    arm: Option<RawArm>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStart {
    waypoint: Option<Spanned<usize>>,
    lift: Option<Spanned<usize>>,
    head: Option<Spanned<usize>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    hfov_deg: Option<Spanned<f32>>,
    width: Option<Spanned<u32>>,
    height: Option<Spanned<u32>>,
    near: Option<Spanned<f32>>,
    far: Option<Spanned<f32>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArm {
    reach: Option<Spanned<f32>>,
    shoulder_height: Option<Spanned<f32>>,
    gripper_opening: Option<Spanned<f32>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    class: Spanned<String>,
    /// The nominal size the user states; default: the class catalogue's.
    size: Option<Spanned<[f32; 3]>>,
    tolerance: Option<Spanned<f32>>,
    /// Reference photographs of the target (PNG, relative to the scene file).
    images: Option<Vec<Spanned<String>>>,
}

// ---------------------------------------------------------------- errors with lines

/// Maps byte offsets of the source text to lines and builds errors.
struct Src<'a> {
    text: &'a str,
    file: &'a str,
}

impl Src<'_> {
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn err<T>(
        &self,
        span: std::ops::Range<usize>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Result<T, SceneError> {
        Err(SceneError::Invalid {
            file: self.file.to_string(),
            line: self.line_of(span.start),
            field: field.into(),
            message: message.into(),
        })
    }

    /// A parse error on the line toml points at, with the field named from
    /// the file's structure there (see [`field_at`]); a missing or unknown
    /// key is named from toml's message, which holds it exactly.
    fn parse_error(&self, e: &toml::de::Error) -> SceneError {
        let start = e.span().map(|s| s.start).unwrap_or(0).min(self.text.len());
        let line = self.line_of(start);
        let (table, key) = field_at(self.text, line);
        let message = e.message().to_string();
        let join = |k: &str| {
            if table.is_empty() {
                k.to_string()
            } else {
                format!("{table}.{k}")
            }
        };
        let field = match (backticked_after(&message, "missing field"), key) {
            (Some(missing), _) => join(&missing),
            (None, _) if backticked_after(&message, "unknown field").is_some() => {
                join(&backticked_after(&message, "unknown field").unwrap_or_default())
            }
            (None, Some(k)) => join(&k),
            (None, None) => table,
        };
        SceneError::Parse {
            file: self.file.to_string(),
            line,
            field,
            message,
        }
    }

    /// An error for a value its [`limits`] rule refused, on the value's line.
    fn limit<T>(
        &self,
        span: std::ops::Range<usize>,
        field: impl Into<String>,
        e: LimitError,
    ) -> Result<T, SceneError> {
        self.err(span, field, e.to_string())
    }
}

/// The `x` in a message like ``missing field `x` `` that follows `what`.
fn backticked_after(message: &str, what: &str) -> Option<String> {
    let rest = &message[message.find(what)? + what.len()..];
    let a = rest.find('`')?;
    let b = rest[a + 1..].find('`')?;
    Some(rest[a + 1..a + 1 + b].to_string())
}

/// The table (`robot`, `objects[2]`, ...) and the key whose value is open at
/// 1-based `line`, read from the file's structure rather than the line's
/// text: lines inside a multi-line array or inline table belong to the key
/// that opened it, and only a line at bracket depth 0 can be a table header
/// (so `[0.7, 0.0],` inside an array is never taken for one).
fn field_at(text: &str, line: usize) -> (String, Option<String>) {
    let mut table = String::new();
    let mut key = None;
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut in_multiline = false;
    for l in text.lines().take(line) {
        let t = l.trim_start();
        if depth == 0 && !in_multiline {
            if let Some(name) = header_name(t) {
                table = if t.starts_with("[[") {
                    let k = match counts.iter_mut().find(|(n, _)| *n == name) {
                        Some((_, k)) => {
                            *k += 1;
                            *k
                        }
                        None => {
                            counts.push((name.clone(), 0));
                            0
                        }
                    };
                    format!("{name}[{k}]")
                } else {
                    name
                };
                key = None;
                continue;
            }
            if let Some(k) = key_name(t) {
                key = Some(k);
            }
        }
        (depth, in_multiline) = scan_brackets(l, depth, in_multiline);
    }
    (table, key)
}

/// `name` of a `[name]` or `[[name]]` header line (a bare or dotted key
/// between the brackets, an optional comment after).
fn header_name(t: &str) -> Option<String> {
    let double = t.starts_with("[[");
    let inner = t.strip_prefix(if double { "[[" } else { "[" })?;
    let close = if double { "]]" } else { "]" };
    let end = inner.find(close)?;
    let rest = inner[end + close.len()..].trim();
    let name = inner[..end].trim();
    let key_like = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ' ' | '"'));
    (key_like && (rest.is_empty() || rest.starts_with('#'))).then(|| name.replace([' ', '"'], ""))
}

/// `key` of a `key = value` line (bare or dotted key).
fn key_name(t: &str) -> Option<String> {
    let (k, _) = t.split_once('=')?;
    let k = k.trim();
    let ok = !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ' ' | '"'));
    ok.then(|| k.replace([' ', '"'], ""))
}

/// Bracket depth after `line`, skipping strings and comments; `multiline`
/// tracks a `"""` string left open.
fn scan_brackets(line: &str, mut depth: usize, mut multiline: bool) -> (usize, bool) {
    let b = line.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if multiline {
            if b[i..].starts_with(b"\"\"\"") {
                multiline = false;
                i += 3;
            } else {
                i += 1;
            }
            continue;
        }
        match b[i] {
            b'#' => break,
            b'"' if b[i..].starts_with(b"\"\"\"") => {
                multiline = true;
                i += 3;
                continue;
            }
            q @ (b'"' | b'\'') => {
                i += 1;
                while i < b.len() && b[i] != q {
                    i += if q == b'"' && b[i] == b'\\' { 2 } else { 1 };
                }
            }
            b'[' | b'{' => depth += 1,
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        i += 1;
    }
    (depth, multiline)
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Checks a vector is finite and strictly positive.
fn check_positive(
    src: &Src,
    s: &Spanned<impl AsRef<[f32]>>,
    field: &str,
) -> Result<(), SceneError> {
    let v = s.get_ref().as_ref();
    if !finite(v) {
        return src.err(s.span(), field, "not a finite number");
    }
    if v.iter().any(|&x| x <= 0.0) {
        return src.err(
            s.span(),
            field,
            format!("sizes must be positive, got {v:?}"),
        );
    }
    Ok(())
}

/// An object's or the nominal target's size: finite, at least
/// [`limits::MIN_OBJECT_SIDE`] and at most [`limits::MAX_ROOM_SIDE`] a side.
fn check_object_size(src: &Src, s: &Spanned<[f32; 3]>, field: &str) -> Result<(), SceneError> {
    check_positive(src, s, field)?;
    let (lo, hi) = (limits::MIN_OBJECT_SIDE, limits::MAX_ROOM_SIDE);
    let v = s.get_ref();
    if v.iter().any(|&x| !(lo..=hi).contains(&x)) {
        return src.err(
            s.span(),
            field,
            format!("object sides must lie in [{lo}, {hi}] m (1 cm is the smallest the camera can resolve), got {v:?}"),
        );
    }
    Ok(())
}

/// A yaw (rad) within [`limits::MAX_ABS_YAW`] (one turn either way).
fn check_yaw(
    src: &Src,
    yaw: f32,
    span: std::ops::Range<usize>,
    field: &str,
) -> Result<(), SceneError> {
    let m = limits::MAX_ABS_YAW;
    if yaw.is_finite() && yaw.abs() <= m {
        return Ok(());
    }
    src.err(
        span,
        field,
        format!("yaw {yaw} is outside [-{m}, {m}] rad (one turn either way)"),
    )
}

fn check_finite(src: &Src, s: &Spanned<impl AsRef<[f32]>>, field: &str) -> Result<(), SceneError> {
    if finite(s.get_ref().as_ref()) {
        Ok(())
    } else {
        src.err(s.span(), field, "not a finite number")
    }
}

fn scalar(
    src: &Src,
    s: &Option<Spanned<f32>>,
    default: f32,
    field: &str,
    lo: f32,
    hi: f32,
) -> Result<f32, SceneError> {
    let Some(s) = s else { return Ok(default) };
    let v = *s.get_ref();
    if !v.is_finite() {
        return src.err(s.span(), field, "not a finite number");
    }
    if v < lo || v > hi {
        return src.err(s.span(), field, format!("{v} is outside [{lo}, {hi}]"));
    }
    Ok(v)
}

/// Distance from (x, y) to an oriented rectangle (0 inside).
fn dist_to_footprint(b: &OBox, x: f32, y: f32) -> f32 {
    let l = b.to_local(&Point3::new(x, y, b.center.z));
    let dx = (l.x.abs() - b.half.x).max(0.0);
    let dy = (l.y.abs() - b.half.y).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

// ---------------------------------------------------------------- building

impl Scene {
    /// Parses and validates a scene; `origin` names the source in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scene, SceneError> {
        if text.len() as u64 > limits::MAX_SCENE_BYTES {
            return Err(SceneError::TooLarge {
                file: origin.to_string(),
                limit: limits::MAX_SCENE_BYTES,
            });
        }
        let src = Src { text, file: origin };
        let raw: RawScene = toml::from_str(text).map_err(|e| src.parse_error(&e))?;
        build(&src, raw)
    }

    /// Parses and validates a scene from raw bytes (a file's content): at
    /// most [`limits::MAX_SCENE_BYTES`], UTF-8 (a bad byte is reported on
    /// its line).
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Scene, SceneError> {
        if bytes.len() as u64 > limits::MAX_SCENE_BYTES {
            return Err(SceneError::TooLarge {
                file: origin.to_string(),
                limit: limits::MAX_SCENE_BYTES,
            });
        }
        match std::str::from_utf8(bytes) {
            Ok(text) => Scene::from_toml_str(text, origin),
            Err(e) => {
                let at = e.valid_up_to();
                Err(SceneError::Parse {
                    file: origin.to_string(),
                    line: bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1,
                    field: String::new(),
                    message: format!("not UTF-8 text (byte {at})"),
                })
            }
        }
    }

    /// Reads, parses and validates a scene file. Reads at most one byte
    /// past [`limits::MAX_SCENE_BYTES`], so an endless file (`/dev/zero`)
    /// is refused at once instead of filling memory.
    pub fn from_path(path: impl AsRef<std::path::Path>) -> Result<Scene, SceneError> {
        use std::io::Read;
        let p = path.as_ref();
        let file = p.display().to_string();
        let io = |source| SceneError::Io {
            file: file.clone(),
            source,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(p)
            .and_then(|f| f.take(limits::MAX_SCENE_BYTES + 1).read_to_end(&mut bytes))
            .map_err(io)?;
        Scene::from_bytes(&bytes, &file)
    }

    /// A built-in scene (compiled in from `scenarios/NAME.toml`).
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        match BUILTIN.iter().find(|(n, _)| *n == name) {
            Some((n, text)) => Scene::from_toml_str(text, &format!("scenarios/{n}.toml")),
            None => Err(SceneError::UnknownBuiltin {
                name: name.to_string(),
                known: Scene::builtin_names().join(", "),
            }),
        }
    }

    /// Names of the built-in scenes.
    pub fn builtin_names() -> Vec<&'static str> {
        BUILTIN.iter().map(|(n, _)| *n).collect()
    }

    /// A built-in name, else a path.
    pub fn load(name_or_path: &str) -> Result<Scene, SceneError> {
        if BUILTIN.iter().any(|(n, _)| *n == name_or_path) {
            Scene::builtin(name_or_path)
        } else {
            Scene::from_path(name_or_path)
        }
    }

    /// All furniture boxes (the static occluders), furniture by furniture.
    pub fn furniture_boxes(&self) -> Vec<OBox> {
        self.furniture
            .iter()
            .flat_map(|f| f.boxes.iter().copied())
            .collect()
    }

    /// The objects' boxes, in object order.
    pub fn object_boxes(&self) -> Vec<OBox> {
        self.objects.iter().map(|o| o.obox).collect()
    }

    /// The shortest the target may be: its nominal height less the tolerance.
    pub fn target_min_height(&self) -> f32 {
        self.target_size.z * (1.0 - self.target_tolerance)
    }

    /// `[target] images` resolved against the scene file's folder.
    pub fn target_image_paths(&self) -> Vec<std::path::PathBuf> {
        let base = std::path::Path::new(&self.origin)
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_default();
        self.target_images.iter().map(|p| base.join(p)).collect()
    }

    /// The target object (the simulator's truth: never for the planner or
    /// the point-cloud perception).
    pub fn target_object(&self) -> &SceneObject {
        &self.objects[self.target]
    }

    /// Index of a support surface by name.
    pub fn surface_index(&self, name: &str) -> Option<usize> {
        self.surfaces.iter().position(|s| s.name == name)
    }

    /// Whether object `i` can be grasped from waypoint `w` (gripper fit and reach at some lift).
    pub fn can_grasp(&self, i: usize, w: usize) -> bool {
        self.objects
            .get(i)
            .is_some_and(|o| self.robot.can_grasp_from(w, &o.obox))
    }
}

/// Built-in scenes: `(name, file text)`.
pub const BUILTIN: &[(&str, &str)] = &[
    ("hidden_1", include_str!("../../../scenarios/hidden_1.toml")),
    ("hidden_2", include_str!("../../../scenarios/hidden_2.toml")),
    ("hidden_3", include_str!("../../../scenarios/hidden_3.toml")),
    ("hidden_4", include_str!("../../../scenarios/hidden_4.toml")),
    (
        "objects_2",
        include_str!("../../../scenarios/objects_2.toml"),
    ),
    (
        "objects_4",
        include_str!("../../../scenarios/objects_4.toml"),
    ),
    (
        "objects_6",
        include_str!("../../../scenarios/objects_6.toml"),
    ),
    (
        "objects_8",
        include_str!("../../../scenarios/objects_8.toml"),
    ),
    (
        "objects_10",
        include_str!("../../../scenarios/objects_10.toml"),
    ),
    (
        "graspable_target",
        include_str!("../../../scenarios/graspable_target.toml"),
    ),
    ("two_deep", include_str!("../../../scenarios/two_deep.toml")),
    ("high_low", include_str!("../../../scenarios/high_low.toml")),
    (
        "large_room",
        include_str!("../../../scenarios/large_room.toml"),
    ),
    (
        "same_class",
        include_str!("../../../scenarios/same_class.toml"),
    ),
    (
        "immovable_occluder",
        include_str!("../../../scenarios/immovable_occluder.toml"),
    ),
    ("one_side", include_str!("../../../scenarios/one_side.toml")),
    (
        "nominal_size",
        include_str!("../../../scenarios/nominal_size.toml"),
    ),
    ("sweep_4", include_str!("../../../scenarios/sweep_4.toml")),
    ("sweep_8", include_str!("../../../scenarios/sweep_8.toml")),
    ("sweep_12", include_str!("../../../scenarios/sweep_12.toml")),
];

/// The free height above an open top stops this far below the ceiling: the
/// ceiling over a tall cabinet is not a place objects stand, and the
/// point-cloud workspace (a surface's clearance) would otherwise take its
/// points for objects (graspable_target: eight slivers of ceiling over the
/// fridge, each reported as an object).
pub const CEILING_MARGIN: f32 = 0.05;

fn build(src: &Src, raw: RawScene) -> Result<Scene, SceneError> {
    let room = build_room(src, &raw.room)?;
    let mut furniture = build_furniture(src, &raw.furniture, &room)?;
    for s in furniture.iter_mut().flat_map(|f| f.surfaces.iter_mut()) {
        s.clearance = s
            .clearance
            .min((room.height - CEILING_MARGIN - s.z).max(0.0));
    }
    let surfaces: Vec<SupportSurface> = furniture
        .iter()
        .flat_map(|f| f.surfaces.iter().cloned())
        .collect();
    let (objects, target) = build_objects(src, &raw.objects, &surfaces, raw.target.span())?;
    check_object_overlaps(src, &raw.objects, &objects, &furniture)?;
    let robot = build_robot(src, &raw.robot, &room, &furniture)?;
    let raw_target = raw.target.get_ref();
    let target_class = raw_target.class.get_ref().clone();
    let class = build_target_size(src, raw_target)?;
    if objects[target].class != target_class {
        return src.err(
            raw_target.class.span(),
            "target.class",
            format!(
                "the target object `{}` is a `{}`, not a `{target_class}`",
                objects[target].name, objects[target].class
            ),
        );
    }
    let reward = match &raw.reward {
        Some(r) => check_reward(src, r.get_ref())?,
        None => RewardOverrides::default(),
    };
    let solver = match &raw.solver {
        Some(s) => check_solver(src, s.get_ref())?,
        None => SolverOverrides::default(),
    };
    let scene = Scene {
        name: raw.name.unwrap_or_else(|| src.file.to_string()),
        description: raw.description.unwrap_or_default(),
        origin: src.file.to_string(),
        room,
        furniture,
        surfaces,
        objects,
        target,
        target_class,
        target_size: class.nominal(),
        target_tolerance: class.tolerance,
        target_images: raw_target
            .images
            .iter()
            .flatten()
            .map(|p| p.get_ref().clone())
            .collect(),
        robot,
        reward,
        solver,
    };
    check_target_coverage(src, &scene, &raw.objects[target])?;
    Ok(scene)
}

/// The nominal size and tolerance of `[target]`: as stated, else the class
/// catalogue's; a class the catalogue lacks needs a stated size.
fn build_target_size(src: &Src, t: &RawTarget) -> Result<crate::classes::ClassSize, SceneError> {
    let class = t.class.get_ref();
    let catalogue = crate::classes::class_size(class);
    let nominal = match (&t.size, catalogue) {
        (Some(s), _) => {
            check_object_size(src, s, "target.size")?;
            *s.get_ref()
        }
        (None, Some(c)) => c.nominal,
        (None, None) => {
            return src.err(
                t.class.span(),
                "target.size",
                format!(
                    "the class `{class}` has no catalogue size: state its nominal size as `size = [x, y, z]` (m) under [target] (known classes: {})",
                    crate::classes::known_classes().join(", ")
                ),
            );
        }
    };
    let tolerance = match &t.tolerance {
        Some(tol) => {
            let v = *tol.get_ref();
            if !(0.0..=0.9).contains(&v) {
                return src.err(
                    tol.span(),
                    "target.tolerance",
                    format!("the relative size tolerance must lie in [0, 0.9], got {v}"),
                );
            }
            v
        }
        None => catalogue.map_or(crate::classes::DEFAULT_TOLERANCE, |c| c.tolerance),
    };
    if let Some(imgs) = &t.images
        && let Some(bad) = imgs.iter().find(|p| p.get_ref().trim().is_empty())
    {
        return src.err(
            bad.span(),
            "target.images",
            "an empty image path".to_string(),
        );
    }
    Ok(crate::classes::ClassSize { nominal, tolerance })
}

/// MODEL.md section 8's fairness rule: every one of the target's 8 cells
/// must be seen from some configuration, after removing the objects the
/// robot can grasp where needed; otherwise no episode can ever declare the
/// target and each would fail after `max_steps`. Cheap against loading a
/// scene (docs/results.md, section 5).
fn check_target_coverage(src: &Src, scene: &Scene, raw: &RawObject) -> Result<(), SceneError> {
    let cov = crate::analysis::target_coverage(scene);
    let unseen = crate::analysis::unseen_cells(&cov);
    if unseen.is_empty() {
        return Ok(());
    }
    let span = raw.target.as_ref().map_or(raw.name.span(), |t| t.span());
    src.err(
        span,
        format!("objects[{}]", scene.target),
        format!(
            "the target `{}` can never be declared: {} of its box {} seen from no configuration of the robot, \
             even after removing every object it can grasp (add a waypoint or head preset that sees it, or move the target)",
            scene.objects[scene.target].name,
            crate::analysis::describe_cells(&unseen),
            if unseen.len() == 1 { "is" } else { "are" },
        ),
    )
}

/// A setting of `[reward]`/`[solver]` through its [`limits`] rule, refused
/// on its own line with the rule's message.
fn setting<T: Copy, U>(
    src: &Src,
    v: &Option<Spanned<T>>,
    field: &str,
    rule: impl Fn(T) -> Result<U, LimitError>,
) -> Result<Option<U>, SceneError> {
    match v {
        Some(s) => rule(*s.get_ref())
            .map(Some)
            .or_else(|e| src.limit(s.span(), field, e)),
        None => Ok(None),
    }
}

/// `[reward]` with the flags' rules ([`limits`]): nothing is truncated or clamped.
fn check_reward(src: &Src, r: &RawReward) -> Result<RewardOverrides, SceneError> {
    let reward = |name| move |v| limits::finite_within(name, v, limits::MAX_ABS_REWARD);
    let log_odds = |name| move |v| limits::finite_within(name, v, limits::MAX_ABS_LOG_ODDS);
    Ok(RewardOverrides {
        r_max: setting(src, &r.r_max, "reward.r_max", reward("r_max"))?,
        r_min: setting(src, &r.r_min, "reward.r_min", reward("r_min"))?,
        r_wrong: setting(src, &r.r_wrong, "reward.r_wrong", reward("r_wrong"))?,
        gamma: setting(src, &r.gamma, "reward.gamma", limits::gamma)?,
        n_odds: setting(src, &r.n_odds, "reward.n_odds", limits::n_odds)?,
        c_t: setting(src, &r.c_t, "reward.c_t", log_odds("c_t"))?,
        c_d: setting(src, &r.c_d, "reward.c_d", log_odds("c_d"))?,
        max_steps: setting(src, &r.max_steps, "reward.max_steps", limits::max_steps)?
            .map(|n| n as usize),
    })
}

/// `[solver]` with the flags' rules ([`limits`]).
fn check_solver(src: &Src, s: &RawSolver) -> Result<SolverOverrides, SceneError> {
    let ucb = |name| move |v| limits::non_negative(name, v, limits::MAX_UCB_CONSTANT);
    Ok(SolverOverrides {
        sims: setting(src, &s.sims, "solver.sims", limits::sims)?.map(|n| n as usize),
        time_ms: setting(src, &s.time_ms, "solver.time_ms", limits::time_ms)?,
        exploration: setting(
            src,
            &s.exploration,
            "solver.exploration",
            ucb("exploration"),
        )?,
        c_b: setting(src, &s.c_b, "solver.c_b", ucb("c_b"))?,
        particles: setting(src, &s.particles, "solver.particles", limits::particles)?,
        grid_resolution: setting(src, &s.grid_resolution, "solver.grid_resolution", |v| {
            limits::grid_resolution(v).map(|_| v)
        })?,
        memory_mib: setting(src, &s.memory_mib, "solver.memory_mib", limits::memory_mib)?,
    })
}

fn build_room(src: &Src, r: &RawRoom) -> Result<Room, SceneError> {
    check_positive(src, &r.size, "room.size")?;
    let origin = match &r.origin {
        Some(o) => {
            check_finite(src, o, "room.origin")?;
            let m = limits::MAX_COORD;
            if o.get_ref().iter().any(|x| x.abs() > m) {
                return src.err(
                    o.span(),
                    "room.origin",
                    format!("coordinates must lie in [-{m}, {m}] m"),
                );
            }
            *o.get_ref()
        }
        None => [0.0, 0.0],
    };
    let height = scalar(
        src,
        &r.height,
        2.5,
        "room.height",
        0.5,
        limits::MAX_ROOM_HEIGHT,
    )?;
    let size = r.size.get_ref();
    let m = limits::MAX_ROOM_SIDE;
    if size[0] > m || size[1] > m {
        return src.err(
            r.size.span(),
            "room.size",
            format!(
                "rooms are at most {m} m a side, got {} x {} m (the point-cloud pipeline's prior map grows with the floor area)",
                size[0], size[1]
            ),
        );
    }
    Ok(Room {
        min: Point2::new(origin[0], origin[1]),
        max: Point2::new(origin[0] + size[0], origin[1] + size[1]),
        height,
    })
}

/// `[[furniture]]`: at most MAX_FURNITURE pieces with unique names, each
/// checked on its own (`build_piece`), none intersecting another.
fn build_furniture(
    src: &Src,
    raw: &[RawFurniture],
    room: &Room,
) -> Result<Vec<Furniture>, SceneError> {
    if let Some(f) = raw.get(limits::MAX_FURNITURE) {
        return src.err(
            f.name.span(),
            format!("furniture[{}]", limits::MAX_FURNITURE),
            format!(
                "a scene holds at most {} pieces of furniture",
                limits::MAX_FURNITURE
            ),
        );
    }
    let mut out: Vec<Furniture> = Vec::with_capacity(raw.len());
    for (i, f) in raw.iter().enumerate() {
        let name = f.name.get_ref();
        if out.iter().any(|o| &o.name == name) {
            return src.err(
                f.name.span(),
                format!("furniture[{i}].name"),
                format!("duplicate furniture name `{name}`"),
            );
        }
        let piece = build_piece(src, f, i, room)?;
        if let Some(o) = out
            .iter()
            .find(|o| o.hull().overlaps(&piece.hull(), OVERLAP_TOL))
        {
            return src.err(
                f.pose.span(),
                format!("furniture[{i}].pose"),
                format!("`{name}` intersects `{}`", o.name),
            );
        }
        out.push(piece);
    }
    Ok(out)
}

/// `furniture[i]`: a valid name, a finite pose, a positive size that suits
/// its kind, inside the room and below its ceiling.
fn build_piece(
    src: &Src,
    f: &RawFurniture,
    i: usize,
    room: &Room,
) -> Result<Furniture, SceneError> {
    let field = |k: &str| format!("furniture[{i}].{k}");
    let name = f.name.get_ref();
    if name.is_empty() || name.contains('/') {
        return src.err(
            f.name.span(),
            field("name"),
            "names must be non-empty and contain no `/`",
        );
    }
    check_finite(src, &f.pose, &field("pose"))?;
    check_yaw(src, f.pose.get_ref()[2], f.pose.span(), &field("pose"))?;
    check_positive(src, &f.size, &field("size"))?;
    let size = Vector3::from(*f.size.get_ref());
    let kind = furniture_kind(src, f, size, &field)?;
    let piece = Furniture::new(name, kind, *f.pose.get_ref(), size, i);
    if piece
        .hull()
        .footprint()
        .iter()
        .any(|p| !room.contains_xy(p[0], p[1], -SUPPORT_TOL))
    {
        return src.err(
            f.pose.span(),
            field("pose"),
            format!("`{name}` sticks out of the room"),
        );
    }
    if size.z > room.height {
        return src.err(
            f.size.span(),
            field("size"),
            format!("`{name}` is taller than the room"),
        );
    }
    Ok(piece)
}

/// The piece's kind: shelves need boards (and only they have them) and room
/// between their side panels; a table must be taller than its top slab.
fn furniture_kind(
    src: &Src,
    f: &RawFurniture,
    size: Vector3<f32>,
    field: &dyn Fn(&str) -> String,
) -> Result<FurnitureKind, SceneError> {
    let kind = match (f.kind, &f.boards) {
        (RawKind::Shelf, Some(b)) => {
            check_shelf_boards(src, b, size, &field("boards"))?;
            FurnitureKind::Shelf {
                boards: b.get_ref().clone(),
            }
        }
        (RawKind::Shelf, None) => {
            return src.err(
                f.name.span(),
                field("boards"),
                "a shelf needs `boards` (heights of board tops)",
            );
        }
        (_, Some(b)) => return src.err(b.span(), field("boards"), "only shelves have boards"),
        (RawKind::Table, None) => FurnitureKind::Table,
        (RawKind::Cabinet, None) => FurnitureKind::Cabinet,
        (RawKind::Bed, None) => FurnitureKind::Bed,
    };
    if let FurnitureKind::Shelf { .. } = kind
        && size.x <= 2.0 * crate::furniture::SHELF_PANEL + 0.01
    {
        return src.err(
            f.size.span(),
            field("size"),
            "a shelf must be wider than its two side panels",
        );
    }
    if kind == FurnitureKind::Table && size.z <= crate::furniture::TABLE_TOP {
        return src.err(
            f.size.span(),
            field("size"),
            "a table must be taller than its top slab",
        );
    }
    Ok(kind)
}

fn check_shelf_boards(
    src: &Src,
    b: &Spanned<Vec<f32>>,
    size: Vector3<f32>,
    field: &str,
) -> Result<(), SceneError> {
    let v = b.get_ref();
    if v.len() > limits::MAX_SHELF_BOARDS {
        return src.err(
            b.span(),
            field,
            format!("a shelf has at most {} boards", limits::MAX_SHELF_BOARDS),
        );
    }
    if v.is_empty() || !finite(v) {
        return src.err(
            b.span(),
            field,
            "boards must be a non-empty list of finite heights",
        );
    }
    let p = crate::furniture::SHELF_PANEL;
    if v[0] < p || v.iter().any(|&z| z > size.z) {
        return src.err(
            b.span(),
            field,
            format!(
                "board heights must lie in [{p}, {}] (the shelf height)",
                size.z
            ),
        );
    }
    if v.windows(2).any(|w| w[1] - w[0] < p + 0.02) {
        return src.err(
            b.span(),
            field,
            "board heights must increase by more than the board thickness + 2 cm",
        );
    }
    Ok(())
}

fn build_objects(
    src: &Src,
    raw: &[RawObject],
    surfaces: &[SupportSurface],
    target_span: std::ops::Range<usize>,
) -> Result<(Vec<SceneObject>, usize), SceneError> {
    if let Some(o) = raw.get(limits::MAX_OBJECTS) {
        return src.err(
            o.name.span(),
            format!("objects[{}]", limits::MAX_OBJECTS),
            format!(
                "a scene holds at most {} objects (occlusion masks are 64-bit)",
                limits::MAX_OBJECTS
            ),
        );
    }
    let mut out: Vec<SceneObject> = Vec::with_capacity(raw.len());
    let mut target = None;
    for (i, o) in raw.iter().enumerate() {
        let field = |k: &str| format!("objects[{i}].{k}");
        let name = o.name.get_ref();
        if name.is_empty() {
            return src.err(o.name.span(), field("name"), "names must be non-empty");
        }
        if out.iter().any(|p| &p.name == name) {
            return src.err(
                o.name.span(),
                field("name"),
                format!("duplicate object name `{name}`"),
            );
        }
        if o.class.get_ref().is_empty() {
            return src.err(o.class.span(), field("class"), "classes must be non-empty");
        }
        check_object_size(src, &o.size, &field("size"))?;
        let size = Vector3::from(*o.size.get_ref());
        let yaw = scalar(
            src,
            &o.yaw,
            0.0,
            &field("yaw"),
            -limits::MAX_ABS_YAW,
            limits::MAX_ABS_YAW,
        )?;
        let movable = scalar(src, &o.movable, 1.0, &field("movable"), 0.0, 1.0)?;
        let (obox, surface) = place_object(src, o, i, size, yaw, surfaces)?;
        let is_target = o.target.as_ref().is_some_and(|t| *t.get_ref());
        if is_target {
            if let Some(prev) = target {
                let t = o.target.as_ref().map(|t| t.span()).unwrap_or(o.name.span());
                return src.err(
                    t,
                    field("target"),
                    format!("a second target (the first is objects[{prev}])"),
                );
            }
            target = Some(i);
        }
        out.push(SceneObject {
            name: name.clone(),
            class: o.class.get_ref().clone(),
            obox,
            texture_seed: o.texture_seed.unwrap_or(i as u64 + 1),
            movable,
            is_target,
            surface,
        });
    }
    match target {
        Some(t) => Ok((out, t)),
        None => src.err(
            target_span,
            "objects.target",
            "no object has `target = true` (exactly one must, the object that [target] describes)",
        ),
    }
}

/// Puts an object on its named surface (`on` + `at`) or checks an absolute `position` rests on one.
fn place_object(
    src: &Src,
    o: &RawObject,
    i: usize,
    size: Vector3<f32>,
    yaw: f32,
    surfaces: &[SupportSurface],
) -> Result<(OBox, usize), SceneError> {
    match (&o.on, &o.position) {
        (Some(on), None) => place_on_surface(src, o, on, i, size, yaw, surfaces),
        (None, Some(p)) => place_at_position(src, o, p, i, size, yaw, surfaces),
        (Some(on), Some(_)) => src.err(
            on.span(),
            object_field(i, "on"),
            "give either `on` (+ `at`) or `position`, not both",
        ),
        (None, None) => src.err(
            o.name.span(),
            object_field(i, "on"),
            "give `on = \"surface\"` (+ `at`) or `position = [x, y, z_bottom]`",
        ),
    }
}

/// `objects[i].k`, the field an error names.
fn object_field(i: usize, k: &str) -> String {
    format!("objects[{i}].{k}")
}

/// The object on surface `on` at `at` (its centre, default 0, 0): it must
/// not overhang the surface nor be taller than the room above it.
fn place_on_surface(
    src: &Src,
    o: &RawObject,
    on: &Spanned<String>,
    i: usize,
    size: Vector3<f32>,
    yaw: f32,
    surfaces: &[SupportSurface],
) -> Result<(OBox, usize), SceneError> {
    let field = |k: &str| object_field(i, k);
    let Some(si) = surfaces.iter().position(|s| &s.name == on.get_ref()) else {
        let known: Vec<&str> = surfaces.iter().map(|s| s.name.as_str()).collect();
        return src.err(
            on.span(),
            field("on"),
            format!(
                "no support surface `{}` (known: {})",
                on.get_ref(),
                known.join(", ")
            ),
        );
    };
    let s = &surfaces[si];
    let at = match &o.at {
        Some(a) => {
            check_finite(src, a, &field("at"))?;
            *a.get_ref()
        }
        None => [0.0, 0.0],
    };
    let xy = s.to_world(Vector2::new(at[0], at[1]));
    let b = OBox::new(
        Point3::new(xy.x, xy.y, s.z + size.z / 2.0),
        s.yaw + yaw,
        size,
    );
    if !s.holds_footprint(&b, SUPPORT_TOL) {
        let span = o.at.as_ref().map(|a| a.span()).unwrap_or(on.span());
        return src.err(
            span,
            field("at"),
            format!("`{}` overhangs `{}` (floating)", o.name.get_ref(), s.name),
        );
    }
    if size.z > s.clearance + SUPPORT_TOL {
        return src.err(
            o.size.span(),
            field("size"),
            format!("too tall for the {:.3} m above `{}`", s.clearance, s.name),
        );
    }
    Ok((b, si))
}

/// The object with its bottom centre at `p`, which must rest on a support surface.
fn place_at_position(
    src: &Src,
    o: &RawObject,
    p: &Spanned<[f32; 3]>,
    i: usize,
    size: Vector3<f32>,
    yaw: f32,
    surfaces: &[SupportSurface],
) -> Result<(OBox, usize), SceneError> {
    check_finite(src, p, &object_field(i, "position"))?;
    if o.at.is_some() {
        return src.err(
            p.span(),
            object_field(i, "at"),
            "`at` is only used with `on`",
        );
    }
    let v = p.get_ref();
    let b = OBox::new(Point3::new(v[0], v[1], v[2] + size.z / 2.0), yaw, size);
    match surfaces
        .iter()
        .position(|s| (s.z - v[2]).abs() <= SUPPORT_TOL && s.holds_footprint(&b, SUPPORT_TOL))
    {
        Some(si) => Ok((b, si)),
        None => src.err(
            p.span(),
            object_field(i, "position"),
            format!(
                "`{}` is floating: no support surface within {SUPPORT_TOL} m under its bottom",
                o.name.get_ref()
            ),
        ),
    }
}

fn check_object_overlaps(
    src: &Src,
    raw: &[RawObject],
    objects: &[SceneObject],
    furniture: &[Furniture],
) -> Result<(), SceneError> {
    for (i, o) in objects.iter().enumerate() {
        let r = &raw[i];
        let span =
            r.at.as_ref()
                .map(|a| a.span())
                .or(r.position.as_ref().map(|p| p.span()))
                .or(r.on.as_ref().map(|o| o.span()))
                .unwrap_or(r.name.span());
        for f in furniture {
            if f.boxes.iter().any(|b| b.overlaps(&o.obox, OVERLAP_TOL)) {
                return src.err(
                    span,
                    format!("objects[{i}]"),
                    format!("`{}` intersects furniture `{}`", o.name, f.name),
                );
            }
        }
        for p in &objects[..i] {
            if p.obox.overlaps(&o.obox, OVERLAP_TOL) {
                return src.err(
                    span,
                    format!("objects[{i}]"),
                    format!("`{}` intersects object `{}`", o.name, p.name),
                );
            }
        }
    }
    Ok(())
}

/// `[robot]`: waypoints, lifts, heads, start configuration, camera and arm,
/// each checked by its own builder.
fn build_robot(
    src: &Src,
    r: &Spanned<RawRobot>,
    room: &Room,
    furniture: &[Furniture],
) -> Result<RobotModel, SceneError> {
    let r = r.get_ref();
    let waypoints = build_waypoints(src, &r.waypoints, room, furniture)?;
    let lifts = build_lifts(src, r.lifts.as_ref())?;
    let heads = build_heads(src, r.heads.as_ref())?;
    let start = build_start(
        src,
        r.start.as_ref(),
        [waypoints.len(), lifts.len(), heads.len()],
    )?;
    Ok(RobotModel {
        waypoints,
        lifts,
        heads,
        start,
        camera: build_camera(src, &r.camera)?,
        arm: build_arm(src, r.arm.as_ref())?,
    })
}

/// `robot.waypoints`: 1 to MAX_WAYPOINTS finite `[x, y, yaw]`, each with
/// room for the base inside the room and clear of the furniture.
fn build_waypoints(
    src: &Src,
    wps: &Spanned<Vec<[f32; 3]>>,
    room: &Room,
    furniture: &[Furniture],
) -> Result<Vec<Waypoint>, SceneError> {
    let span = wps.span();
    let wps = wps.get_ref();
    if wps.is_empty() || wps.len() > limits::MAX_WAYPOINTS {
        return src.err(
            span,
            "robot.waypoints",
            format!(
                "give 1 to {} waypoints, got {}",
                limits::MAX_WAYPOINTS,
                wps.len()
            ),
        );
    }
    let mut waypoints = Vec::with_capacity(wps.len());
    for (i, w) in wps.iter().enumerate() {
        let field = format!("robot.waypoints[{i}]");
        if !finite(w) {
            return src.err(span, field, "not a finite number");
        }
        check_yaw(src, w[2], span.clone(), &field)?;
        if !room.contains_xy(w[0], w[1], ROBOT_RADIUS) {
            return src.err(
                span,
                field,
                format!(
                    "({}, {}) is outside the room (base radius {ROBOT_RADIUS} m)",
                    w[0], w[1]
                ),
            );
        }
        if let Some(f) = furniture
            .iter()
            .find(|f| dist_to_footprint(&f.hull(), w[0], w[1]) < ROBOT_RADIUS)
        {
            return src.err(
                span,
                field,
                format!("({}, {}) puts the base inside `{}`", w[0], w[1], f.name),
            );
        }
        waypoints.push(Waypoint {
            x: w[0],
            y: w[1],
            yaw: w[2],
        });
    }
    Ok(waypoints)
}

/// `robot.lifts`: 1 to MAX_LIFTS torso heights in [0, 0.5] m; default a Fetch's three.
fn build_lifts(src: &Src, lifts: Option<&Spanned<Vec<f32>>>) -> Result<Vec<f32>, SceneError> {
    let Some(l) = lifts else {
        return Ok(vec![0.0, 0.19, 0.386]);
    };
    let v = l.get_ref();
    if v.is_empty()
        || v.len() > limits::MAX_LIFTS
        || !finite(v)
        || v.iter().any(|&x| !(0.0..=0.5).contains(&x))
    {
        return src.err(
            l.span(),
            "robot.lifts",
            format!(
                "lifts must be a list of 1 to {} heights in [0, 0.5] m",
                limits::MAX_LIFTS
            ),
        );
    }
    Ok(v.clone())
}

/// `robot.heads`: 1 to MAX_HEADS `[pan, tilt]` presets within the head's range.
fn build_heads(src: &Src, heads: Option<&Spanned<Vec<[f32; 2]>>>) -> Result<Vec<Head>, SceneError> {
    let Some(h) = heads else {
        return Ok(default_heads());
    };
    let v = h.get_ref();
    if v.is_empty()
        || v.len() > limits::MAX_HEADS
        || v.iter()
            .any(|p| !finite(p) || p[0].abs() > 3.2 || p[1].abs() > 1.6)
    {
        return src.err(
            h.span(),
            "robot.heads",
            format!(
                "heads must be a list of 1 to {} [pan, tilt], |pan| <= 3.2, |tilt| <= 1.6",
                limits::MAX_HEADS
            ),
        );
    }
    Ok(v.iter()
        .map(|p| Head {
            pan: p[0],
            tilt: p[1],
        })
        .collect())
}

/// `[robot.start]`: indices into the waypoints, lifts and heads (`counts`);
/// default waypoint 0, lift 0, the middle head.
fn build_start(
    src: &Src,
    s: Option<&RawStart>,
    [n_waypoints, n_lifts, n_heads]: [usize; 3],
) -> Result<Config, SceneError> {
    let mut start = Config {
        waypoint: 0,
        lift: 0,
        head: n_heads / 2,
    };
    let Some(s) = s else { return Ok(start) };
    for (v, n, name, dst) in [
        (&s.waypoint, n_waypoints, "waypoint", &mut start.waypoint),
        (&s.lift, n_lifts, "lift", &mut start.lift),
        (&s.head, n_heads, "head", &mut start.head),
    ] {
        if let Some(v) = v {
            if *v.get_ref() >= n {
                return src.err(
                    v.span(),
                    format!("robot.start.{name}"),
                    format!("index {} out of range (there are {n})", v.get_ref()),
                );
            }
            *dst = *v.get_ref();
        }
    }
    Ok(start)
}

/// `[robot.arm]`: reach, shoulder height and gripper opening; default a Fetch's.
fn build_arm(src: &Src, a: Option<&RawArm>) -> Result<ArmSpec, SceneError> {
    let Some(a) = a else {
        return Ok(ArmSpec::default());
    };
    Ok(ArmSpec {
        reach: scalar(src, &a.reach, 0.95, "robot.arm.reach", 0.01, 5.0)?,
        shoulder_height: scalar(
            src,
            &a.shoulder_height,
            0.73,
            "robot.arm.shoulder_height",
            0.0,
            3.0,
        )?,
        gripper_opening: scalar(
            src,
            &a.gripper_opening,
            0.10,
            "robot.arm.gripper_opening",
            0.001,
            1.0,
        )?,
    })
}

fn build_camera(src: &Src, c: &Option<RawCamera>) -> Result<CameraSpec, SceneError> {
    let d = CameraSpec::default();
    let Some(c) = c else { return Ok(d) };
    let hfov = scalar(src, &c.hfov_deg, 60.0, "robot.camera.hfov_deg", 1.0, 170.0)?.to_radians();
    let near = scalar(src, &c.near, d.near, "robot.camera.near", 0.001, 100.0)?;
    let far = scalar(src, &c.far, d.far, "robot.camera.far", 0.001, 1000.0)?;
    if far <= near {
        let span = c
            .far
            .as_ref()
            .or(c.near.as_ref())
            .map(|s| s.span())
            .unwrap_or(0..0);
        return src.err(span, "robot.camera.far", "far must exceed near");
    }
    let mut dims = [d.width, d.height];
    for (k, (v, name)) in [(&c.width, "width"), (&c.height, "height")]
        .into_iter()
        .enumerate()
    {
        if let Some(v) = v {
            if !(1..=limits::MAX_CAMERA_SIDE).contains(v.get_ref()) {
                return src.err(
                    v.span(),
                    format!("robot.camera.{name}"),
                    format!("must be in 1..={} pixels", limits::MAX_CAMERA_SIDE),
                );
            }
            dims[k] = *v.get_ref();
        }
    }
    if let Err(e) = limits::camera_size(dims[0], dims[1]) {
        let span = c
            .height
            .as_ref()
            .or(c.width.as_ref())
            .map_or(0..0, |s| s.span());
        return src.limit(span, "robot.camera", e);
    }
    Ok(CameraSpec {
        hfov,
        width: dims[0],
        height: dims[1],
        near,
        far,
    })
}

/// Default heads: pan {-0.7, 0, 0.7} x tilt {0, 0.4, 0.8}, index `3 * pan_i + tilt_i`
/// (so index 4 is pan 0, tilt 0.4).
pub fn default_heads() -> Vec<Head> {
    let mut v = Vec::with_capacity(9);
    for pan in [-0.7, 0.0, 0.7] {
        for tilt in [0.0, 0.4, 0.8] {
            v.push(Head { pan, tilt });
        }
    }
    v
}
