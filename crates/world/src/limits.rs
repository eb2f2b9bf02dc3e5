//! Bounds on every size and setting that input controls: scene files, their
//! `[solver]`/`[reward]` overrides and the command-line flags that set the
//! same things.
//!
//! One table of rules, used by the scene loader ([`crate::scene`]) and by the
//! search crate's settings check behind the flags, so that a value refused in
//! a file is refused on the command line with the same words. Each limit is
//! far above what the paper's experiments use and low enough that one
//! hostile input cannot exhaust memory or run for days (issue 15, findings
//! 6-9); the message of each refusal names the limit.

use core::f32::consts::TAU;

/// Largest scene file read (bytes). The built-in scenes are about 4 KB; a
/// megabyte leaves room for hand-written scenes with many objects while
/// `--scenario /dev/zero` is refused after reading one megabyte.
pub const MAX_SCENE_BYTES: u64 = 1 << 20;

/// Largest room side (m). The point-cloud pipeline samples the prior map's
/// floor and walls every 2 cm, so its memory and time grow with the floor
/// area (measured: docs/results.md, section 5, the "room" row). Rooms of
/// the paper's kind are under 10 m, so the bound costs nothing real.
pub const MAX_ROOM_SIDE: f32 = 20.0;
/// Tallest room (m); walls are sampled like the floor.
pub const MAX_ROOM_HEIGHT: f32 = 10.0;
/// Largest |coordinate| of a room origin (m): beyond it, f32 positions lose
/// the millimetres the geometry tests rely on.
pub const MAX_COORD: f32 = 1000.0;
/// Smallest side of an object or of the nominal target size (m). A 1 cm
/// object shows the camera at most a few pixels and no point-cloud cluster;
/// a 1e-6 m target could never be declared.
pub const MIN_OBJECT_SIDE: f32 = 0.01;
/// Largest |yaw| of a waypoint, an object or a piece of furniture (rad):
/// one turn either way. Anything larger is a typo, and 1e30 rad has no
/// meaningful f32 sine.
pub const MAX_ABS_YAW: f32 = TAU;

/// Most waypoints: [`crate::robot`] configurations are stored in `u8`s and
/// the search crate's grasp masks in a `u64`.
pub const MAX_WAYPOINTS: usize = 64;
/// Most torso lift presets.
pub const MAX_LIFTS: usize = 16;
/// Most head (pan, tilt) presets.
pub const MAX_HEADS: usize = 64;
/// Most objects: occlusion masks are 64-bit.
pub const MAX_OBJECTS: usize = 64;
/// Most pieces of furniture (each is a few boxes that every ray tests).
pub const MAX_FURNITURE: usize = 64;
/// Most boards of one shelf.
pub const MAX_SHELF_BOARDS: usize = 16;
/// Most camera pixels (width x height): a 2048 x 2048 frame, 55 times the
/// default 320 x 240 (the pipeline's cost per frame: docs/results.md, "Time
/// per frame").
pub const MAX_CAMERA_PIXELS: u64 = 2048 * 2048;
/// Largest camera side (pixels).
pub const MAX_CAMERA_SIDE: u32 = 4096;

/// Most simulations per planning step: minutes per step at the object
/// search's rate (docs/results.md, "Does reuse pay?", the time-budget table);
/// the paper's 60 s budget is a few million.
pub const MAX_SIMS: u64 = 10_000_000;
/// Longest planning time per step (ms): ten minutes, ten times the paper's.
pub const MAX_TIME_MS: u64 = 600_000;
/// Most belief particles. A particle of the object search is 1,920 bytes,
/// so a million is 1.9 GB; `1e8` aborted the process on allocation.
pub const MAX_PARTICLES: u64 = 1_000_000;
/// Most search threads (root-parallel trees, sharing the memory budget) or
/// parallel episodes.
pub const MAX_THREADS: u64 = 256;
/// Longest episode (steps). MODEL.md uses 50.
pub const MAX_STEPS: u64 = 10_000;
/// Finest and coarsest guess-grid resolution (m), as `--grid-resolution`.
pub const GRID_RESOLUTION: (f64, f64) = (0.005, 1.0);
/// Largest |reward| (`r_max`, `r_min`, `r_wrong`): far above MODEL.md's
/// 1e5, low enough that discounted sums stay exact in f64.
pub const MAX_ABS_REWARD: f64 = 1e12;
/// Largest |log-odds threshold| (`c_t`, `c_d`); cell log-odds are clamped
/// to +-10 by default.
pub const MAX_ABS_LOG_ODDS: f64 = 1e3;
/// Largest UCB constant (`exploration`, `c_b`).
pub const MAX_UCB_CONSTANT: f64 = 1e12;

/// A value outside its rule. The text names the setting, the rule (with the
/// limit) and the value, e.g. `sims must be in 1..=10000000, got 0`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{name} must be {rule}, got {got}")]
pub struct LimitError {
    /// The setting's name as in a scene file (`sims`, `particles`, ...).
    pub name: &'static str,
    /// The rule, with its limit.
    pub rule: String,
    /// The refused value as given.
    pub got: String,
}

fn refuse<T>(name: &'static str, rule: String, got: impl ToString) -> Result<T, LimitError> {
    Err(LimitError {
        name,
        rule,
        got: got.to_string(),
    })
}

/// An integer in `lo..=hi`.
pub fn int_in(name: &'static str, v: u64, lo: u64, hi: u64, what: &str) -> Result<u64, LimitError> {
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        refuse(name, format!("in {lo}..={hi} ({what})"), v)
    }
}

/// A finite number with `|v| <= max`.
pub fn finite_within(name: &'static str, v: f64, max: f64) -> Result<f64, LimitError> {
    if v.is_finite() && v.abs() <= max {
        Ok(v)
    } else {
        refuse(name, format!("a finite number with |{name}| <= {max:e}"), v)
    }
}

/// A finite number in `[0, max]`.
pub fn non_negative(name: &'static str, v: f64, max: f64) -> Result<f64, LimitError> {
    if v.is_finite() && (0.0..=max).contains(&v) {
        Ok(v)
    } else {
        refuse(name, format!("a finite number in [0, {max:e}]"), v)
    }
}

/// Simulations per planning step (`--sims`, `[solver] sims`).
pub fn sims(n: u64) -> Result<u64, LimitError> {
    int_in("sims", n, 1, MAX_SIMS, "simulations per planning step")
}

/// Planning time per step (`--time-ms`, `[solver] time_ms`).
pub fn time_ms(t: u64) -> Result<u64, LimitError> {
    int_in(
        "time_ms",
        t,
        1,
        MAX_TIME_MS,
        "milliseconds per planning step",
    )
}

/// Most memory of the search trees (`--memory-mib`, `[solver] memory_mib`), MiB.
pub const MEMORY_MIB: (u64, u64) = (16, 1 << 20);

/// The search trees' memory budget in MiB (`--memory-mib`, `[solver] memory_mib`).
pub fn memory_mib(n: u64) -> Result<u64, LimitError> {
    int_in(
        "memory_mib",
        n,
        MEMORY_MIB.0,
        MEMORY_MIB.1,
        "MiB for the search trees",
    )
}

/// Belief particles (`--particles`, `[solver] particles`).
pub fn particles(n: u64) -> Result<usize, LimitError> {
    int_in("particles", n, 1, MAX_PARTICLES, "belief particles").map(|n| n as usize)
}

/// Search threads or parallel jobs (`--threads`, `--jobs`).
pub fn threads(name: &'static str, n: u64) -> Result<usize, LimitError> {
    int_in(name, n, 1, MAX_THREADS, "threads").map(|n| n as usize)
}

/// Episode length (`[reward] max_steps`); refuses values a `u32` would truncate.
pub fn max_steps(n: u64) -> Result<u32, LimitError> {
    int_in("max_steps", n, 1, MAX_STEPS, "steps per episode").map(|n| n as u32)
}

/// How many of an object's 8 log-odds the declaring rule averages (`--n-odds`, `[reward] n_odds`).
pub fn n_odds(n: u64) -> Result<usize, LimitError> {
    int_in("n_odds", n, 1, 8, "an object has 8 log-odds").map(|n| n as usize)
}

/// Guess-grid resolution in metres (`--grid-resolution`, `[solver] grid_resolution`).
/// Refused, not clamped: a clamped value would silently run another experiment.
pub fn grid_resolution(r: f64) -> Result<f32, LimitError> {
    let (lo, hi) = GRID_RESOLUTION;
    // Compared in f32, the type the grid and the flag use (0.005f32 is
    // 0.004999999888 as an f64).
    if r.is_finite() && (lo as f32..=hi as f32).contains(&(r as f32)) {
        Ok(r as f32)
    } else {
        refuse("grid_resolution", format!("in [{lo}, {hi}] m"), r)
    }
}

/// Discount factor (`[reward] gamma`).
pub fn gamma(g: f64) -> Result<f64, LimitError> {
    if g > 0.0 && g <= 1.0 {
        Ok(g)
    } else {
        refuse("gamma", "in (0, 1]".into(), g)
    }
}

/// Camera image size: each side in `1..=MAX_CAMERA_SIDE`, at most [`MAX_CAMERA_PIXELS`] in all.
pub fn camera_size(width: u32, height: u32) -> Result<(u32, u32), LimitError> {
    let side = |name, v: u32| int_in(name, u64::from(v), 1, u64::from(MAX_CAMERA_SIDE), "pixels");
    side("width", width)?;
    side("height", height)?;
    let px = u64::from(width) * u64::from(height);
    if px > MAX_CAMERA_PIXELS {
        return refuse(
            "width x height",
            format!("at most {MAX_CAMERA_PIXELS} pixels (2048 x 2048)"),
            format!("{width} x {height} = {px}"),
        );
    }
    Ok((width, height))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_setting_rule_limit_and_value() {
        let e = sims(0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "sims must be in 1..=10000000 (simulations per planning step), got 0"
        );
        assert!(
            particles(1_000_000_000)
                .unwrap_err()
                .to_string()
                .contains("1000000")
        );
        assert_eq!(max_steps(4_294_967_297).unwrap_err().got, "4294967297");
        assert!(
            grid_resolution(1e-9)
                .unwrap_err()
                .to_string()
                .contains("[0.005, 1] m")
        );
        assert!(grid_resolution(f64::NAN).is_err());
        assert!(gamma(0.0).is_err() && gamma(f64::NAN).is_err() && gamma(1.0).is_ok());
        assert!(finite_within("r_max", f64::INFINITY, MAX_ABS_REWARD).is_err());
        assert!(non_negative("c_b", -1.0, MAX_UCB_CONSTANT).is_err());
    }

    #[test]
    fn limits_accept_their_bounds() {
        assert_eq!(sims(MAX_SIMS), Ok(MAX_SIMS));
        assert!(sims(MAX_SIMS + 1).is_err());
        assert_eq!(time_ms(MAX_TIME_MS), Ok(MAX_TIME_MS));
        assert!(time_ms(0).is_err());
        assert_eq!(max_steps(50), Ok(50));
        assert_eq!(n_odds(8), Ok(8));
        assert!(n_odds(9).is_err());
        assert_eq!(camera_size(2048, 2048), Ok((2048, 2048)));
        let e = camera_size(4096, 4096).unwrap_err();
        assert!(e.to_string().contains("at most 4194304 pixels"), "{e}");
        assert!(camera_size(0, 10).is_err());
    }
}
