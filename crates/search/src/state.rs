//! One particle of the object-search belief (MODEL.md section 2), its actions
//! (section 3) and the coarse observation key the tree branches on (section 4).
//!
//! A state is plain old data of fixed capacity, so that cloning a particle at
//! the start of every simulation is a `memcpy`, never an allocation.

use world::OBox;

/// The most objects a state can hold (detected ones; the guess is extra).
/// Fixed so that a state is `Copy`-sized data and the key fits in a `u64`.
pub const MAX_OBJECTS: usize = 24;

/// Index of a robot configuration: waypoint, lift and head preset.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub struct RobotConf {
    pub waypoint: u8,
    pub lift: u8,
    pub head: u8,
}

/// An action of MODEL.md section 3. Indices refer to waypoints, lifts, heads
/// and detected objects (in order of discovery).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Action {
    MoveBase(u8),
    MoveLift(u8),
    MoveHead(u8),
    RemoveObject(u8),
    DeclareObject(u8),
    /// Declare the guessed target object: legal inside the tree only, never
    /// at the root, since it cannot be executed.
    DeclareGuess,
}

impl std::fmt::Display for Action {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Action::MoveBase(i) => write!(f, "move_base_{i}"),
            Action::MoveLift(i) => write!(f, "move_lift_{i}"),
            Action::MoveHead(i) => write!(f, "move_head_{i}"),
            Action::RemoveObject(i) => write!(f, "remove_object_{i}"),
            Action::DeclareObject(i) => write!(f, "declare_object_{i}"),
            Action::DeclareGuess => write!(f, "declare_guess"),
        }
    }
}

/// Which object the particle believes is the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    /// The guessed target object (not yet detected).
    Guess,
    /// Detected object `i`.
    Object(u8),
    /// No hypothesis (the `pomcp` baseline before anything is detected).
    Unknown,
}

/// The per-object part of a state (MODEL.md `ObjectState`, minus the box,
/// which lives in [`SearchState::boxes`] so visibility can take a slice).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjState {
    /// Log-odds that each of the 8 octant cells intersects the target.
    pub log_odds: [f32; 8],
    /// Bit `w` set: graspable (reach and gripper) from waypoint `w`. Known
    /// geometry, computed once at detection.
    pub grasp_from: u64,
    /// Sampled per particle from `r_move`.
    pub movable: bool,
    /// Put away by a successful `remove_object`: no longer occludes.
    pub removed: bool,
    /// Marked not-the-target by the `C_d` rule: its log-odds stop changing.
    pub obstacle: bool,
    /// The object's own detection probability (0: use the global `p_d`);
    /// read only with `SearchParams::per_object_detection`.
    pub p_detect: f32,
    /// Ceiling of the cells' log-odds in tenths (`u8::MAX`: none), from the
    /// object's latest score (`SearchParams::score_ceiling`). A byte, so that
    /// the struct keeps its size.
    pub ceiling: u8,
}

impl ObjState {
    /// A freshly detected object with all cells at log-odds 0.
    pub fn fresh(grasp_from: u64, movable: bool) -> Self {
        Self {
            log_odds: [0.0; 8],
            grasp_from,
            movable,
            removed: false,
            obstacle: false,
            p_detect: 0.0,
            ceiling: u8::MAX,
        }
    }

    /// The highest log-odds a cell may hold ([`Self::ceiling`]).
    #[inline]
    pub fn max_log_odds(&self, l_max: f32) -> f32 {
        max_log_odds(self.ceiling, l_max)
    }
}

/// The log-odds a [`ObjState::ceiling`] allows, `l_max` at most.
#[inline]
pub fn max_log_odds(ceiling: u8, l_max: f32) -> f32 {
    if ceiling == u8::MAX {
        l_max
    } else {
        (ceiling as f32 * 0.1).min(l_max)
    }
}

/// One particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchState {
    pub conf: RobotConf,
    /// Detected objects; only the first `n` entries are meaningful.
    pub objects: [ObjState; MAX_OBJECTS],
    /// Their boxes, parallel to `objects`.
    pub boxes: [OBox; MAX_OBJECTS],
    pub n: u8,
    /// Objects at index `>= n_old` were just added by growth and act one-way
    /// (they do not occlude older ones) until `settle`.
    pub n_old: u8,
    /// The guessed target object (its box is the target's nominal size at a
    /// position drawn from the grid).
    pub guess: ObjState,
    pub guess_box: OBox,
    /// The grid cell the guess stands on.
    pub guess_cell: u32,
    /// Whether this problem uses a guess object at all (`pomcp` does not).
    pub has_guess: bool,
    pub target: Target,
    /// Episode step count (the real steps taken plus the simulated ones).
    pub step: u32,
    /// Objects whose real grasp failed from the current base pose (bit `i`):
    /// the base's localization error that made it fail stays until the base
    /// moves again, so retrying from the same pose only spends steps. A
    /// known part, cleared by `move_base`.
    pub grasp_failed_here: u64,
}

impl SearchState {
    /// The detected objects' states.
    pub fn objects(&self) -> &[ObjState] {
        &self.objects[..self.n as usize]
    }

    /// Bitmask of objects that still occlude (detected and not removed).
    pub fn active_mask(&self) -> u64 {
        self.objects()
            .iter()
            .enumerate()
            .filter(|(_, o)| !o.removed)
            .fold(0u64, |m, (i, _)| m | (1u64 << i))
    }
}

/// A detection outcome in the coarse key (2 bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Outcome {
    Unseen = 0,
    Target = 1,
    NonTarget = 2,
}

/// The coarse observation the tree branches on: 2 bits per object slot,
/// slot 0 for the guess, slot `i + 1` for detected object `i`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct ObsKey(pub u64);

impl ObsKey {
    /// Slot of the guess object.
    pub const GUESS: usize = 0;

    /// Slot of detected object `i`.
    pub fn object_slot(i: usize) -> usize {
        i + 1
    }

    pub fn set(&mut self, slot: usize, o: Outcome) {
        self.0 = (self.0 & !(3u64 << (2 * slot))) | ((o as u64) << (2 * slot));
    }

    pub fn get(&self, slot: usize) -> Outcome {
        match (self.0 >> (2 * slot)) & 3 {
            1 => Outcome::Target,
            2 => Outcome::NonTarget,
            _ => Outcome::Unseen,
        }
    }

    /// The key with the guess slot cleared: a real observation never contains
    /// the guess, so real keys are compared to simulated ones without it.
    pub fn without_guess(self) -> Self {
        Self(self.0 & !3u64)
    }

    /// The key restricted to the first `n` detected objects (and no guess):
    /// what the tree built before objects `n..` appeared could have observed.
    pub fn restricted(self, n: usize) -> Self {
        let bits = 2 * (n + 1);
        let mask = if bits >= 64 {
            u64::MAX
        } else {
            (1u64 << bits) - 1
        };
        Self(self.0 & mask).without_guess()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_slots_round_trip_and_restrict() {
        let mut k = ObsKey::default();
        k.set(ObsKey::GUESS, Outcome::Target);
        k.set(ObsKey::object_slot(0), Outcome::NonTarget);
        k.set(ObsKey::object_slot(3), Outcome::Target);
        assert_eq!(k.get(ObsKey::GUESS), Outcome::Target);
        assert_eq!(k.get(1), Outcome::NonTarget);
        assert_eq!(k.get(4), Outcome::Target);
        assert_eq!(k.get(2), Outcome::Unseen);
        assert_eq!(k.without_guess().get(0), Outcome::Unseen);
        let r = k.restricted(2);
        assert_eq!(r.get(1), Outcome::NonTarget);
        assert_eq!(r.get(4), Outcome::Unseen);
        k.set(1, Outcome::Unseen);
        assert_eq!(k.get(1), Outcome::Unseen);
    }

    #[test]
    fn action_names_follow_the_paper() {
        assert_eq!(Action::MoveBase(2).to_string(), "move_base_2");
        assert_eq!(Action::RemoveObject(4).to_string(), "remove_object_4");
        assert_eq!(Action::DeclareObject(0).to_string(), "declare_object_0");
    }
}
