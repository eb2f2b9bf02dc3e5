//! What a user can say about a target before the robot has seen it: its
//! class, and the class's nominal size with a tolerance.
//!
//! A real user asks for "a mug", not for "the mug of 8.0 x 8.0 x 10.0 cm that
//! stands at (2.1, 0.4)": the planner's guess object, the grid's usable cells
//! and the detector's size prior must work from a class size that is not the
//! instance's size. The sizes below are catalogue sizes of everyday objects
//! (an 11 oz mug, a 330 ml can, a 400 g food tin, ...), written down from
//! those objects and not from the scenes: no built-in scene's instance has
//! exactly its class's nominal size.

use nalgebra::Vector3;

/// A class's nominal full size and relative tolerance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassSize {
    /// Full extents (x, y any order; z the height), metres.
    pub nominal: [f32; 3],
    /// How far (relative) an instance's sides may stray from `nominal`.
    pub tolerance: f32,
}

impl ClassSize {
    /// The nominal size as a vector.
    pub fn nominal(&self) -> Vector3<f32> {
        Vector3::new(self.nominal[0], self.nominal[1], self.nominal[2])
    }

    /// The shortest height an instance of this class can have: support
    /// surfaces with less clearance cannot hold it.
    pub fn min_height(&self) -> f32 {
        self.nominal[2] * (1.0 - self.tolerance)
    }
}

/// Default tolerance when a scene states a size without one.
pub const DEFAULT_TOLERANCE: f32 = 0.2;

/// The catalogue: class name, nominal size (m), tolerance.
const CLASSES: &[(&str, [f32; 3], f32)] = &[
    ("cup", [0.085, 0.085, 0.095], 0.25),
    ("mug", [0.085, 0.085, 0.095], 0.25),
    ("glass", [0.07, 0.07, 0.11], 0.25),
    ("can", [0.066, 0.066, 0.115], 0.15),
    ("tin", [0.073, 0.073, 0.105], 0.2),
    ("jar", [0.08, 0.08, 0.13], 0.3),
    ("bottle", [0.07, 0.07, 0.24], 0.3),
    ("mill", [0.055, 0.055, 0.19], 0.25),
    ("bowl", [0.15, 0.15, 0.07], 0.3),
    ("vase", [0.1, 0.1, 0.25], 0.4),
    ("remote", [0.05, 0.17, 0.025], 0.3),
    ("clock", [0.2, 0.06, 0.2], 0.4),
];

/// The catalogue size of `class`, when it is known.
pub fn class_size(class: &str) -> Option<ClassSize> {
    CLASSES
        .iter()
        .find(|(n, ..)| *n == class)
        .map(|&(_, nominal, tolerance)| ClassSize { nominal, tolerance })
}

/// The classes the catalogue knows, for error messages.
pub fn known_classes() -> Vec<&'static str> {
    CLASSES.iter().map(|(n, ..)| *n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_class_is_valid() {
        for n in known_classes() {
            let c = class_size(n).unwrap();
            assert!(c.nominal.iter().all(|&x| (0.01..1.0).contains(&x)), "{n}");
            assert!((0.0..0.5).contains(&c.tolerance), "{n}");
            assert!(c.min_height() < c.nominal[2]);
        }
        assert!(class_size("unicorn").is_none());
    }
}
