//! The guessed target object's grid world (appendix A, MODEL.md section 5).
//!
//! One log-odds per cell of a regular grid over every support surface that
//! the target stands there. Each real observation updates it (cases a-d of
//! appendix A's proof); each planning step draws guess positions from its
//! normalised probabilities. Cells hidden behind obstacles keep their mass,
//! so guesses land behind them.

use nalgebra::Point3;
use rand::{Rng, RngExt};
use world::{OBox, SupportSurface, grid::SurfaceGrid};

use crate::params::sigmoid;

/// How a real observation touched a cell (appendix A's cases).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellCase {
    /// a: seen, and no detected object stands on it.
    SeenFree,
    /// b: under a detected object reported as not the target.
    UnderNonTarget,
    /// c: under a detected object reported as the target.
    UnderTarget,
    /// d: not seen (outside the field of view, or occluded): unchanged.
    Unseen,
}

/// The guess grid.
#[derive(Clone, Debug)]
pub struct GuessGrid {
    /// The cells (world's support-surface grid, shared with visibility).
    pub grid: SurfaceGrid,
    /// Whether the target fits on the cell's surface (its clearance): cells
    /// where it cannot stand have probability 0.
    pub usable: Vec<bool>,
    pub log_odds: Vec<f32>,
    /// Whether a cell was ever in case a, b or c.
    pub ever_seen: Vec<bool>,
    /// The log-odds step `Delta_g` of every update.
    pub delta_g: f32,
    /// Clamp of the log-odds.
    pub l_max: f32,
    /// Cumulative normalised probabilities, rebuilt after each update.
    cdf: Vec<f64>,
    /// Sum over usable cells of each one's likelihood ratio
    /// ([`Self::likelihood_share`]), kept up to date cell by cell as
    /// updates change them (an `exp` per changed cell, not per cell).
    ratio_sum: f64,
}

/// Errors of grid construction.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error("grid resolution must be positive and at most 1 m, got {0}")]
    Resolution(f32),
    #[error(
        "the scene has no support surface with the clearance for the target ({0:.3} m, its class's shortest)"
    )]
    NoCells(f32),
}

impl GuessGrid {
    /// The guess grid over `grid`'s cells; surfaces whose clearance is below
    /// `min_height`, the shortest the target class allows
    /// ([`world::Scene::target_min_height`]), hold no probability.
    pub fn new(
        grid: SurfaceGrid,
        surfaces: &[SupportSurface],
        min_height: f32,
        delta_g: f32,
        l_max: f32,
    ) -> Result<Self, GridError> {
        if !(grid.resolution > 0.0 && grid.resolution <= 1.0) {
            return Err(GridError::Resolution(grid.resolution));
        }
        let usable: Vec<bool> = grid
            .cells
            .iter()
            .map(|c| {
                surfaces
                    .get(c.surface as usize)
                    .is_some_and(|s| s.clearance >= min_height)
            })
            .collect();
        if !usable.iter().any(|u| *u) {
            return Err(GridError::NoCells(min_height));
        }
        let n = grid.cells.len();
        let mut g = Self {
            grid,
            usable,
            log_odds: vec![0.0; n],
            ever_seen: vec![false; n],
            delta_g,
            l_max,
            cdf: Vec::with_capacity(n),
            ratio_sum: 0.0,
        };
        g.rebuild_cdf();
        g.recount_ratios();
        Ok(g)
    }

    /// The grid an episode starts from with the defaults: 2 cm cells,
    /// `Delta_g` 0.85, log-odds clamped at 10.
    pub fn for_scene(scene: &world::Scene) -> Result<Self, GridError> {
        Self::new(
            SurfaceGrid::new(scene, 0.02),
            &scene.surfaces,
            scene.target_min_height(),
            0.85,
            10.0,
        )
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.log_odds.len()
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.log_odds.is_empty()
    }

    /// Classifies every cell for one real observation: `seen[c]` says the
    /// camera saw cell `c` unoccluded; `objects` are the detected objects seen
    /// in this frame with whether they were reported as the target.
    pub fn classify(&self, seen: &[bool], objects: &[(OBox, bool)], out: &mut Vec<CellCase>) {
        out.clear();
        out.extend(self.grid.cells.iter().zip(seen).map(|(c, &s)| {
            let under = objects.iter().find(|(b, _)| stands_under(b, &c.center));
            match under {
                Some((_, true)) => CellCase::UnderTarget,
                Some((_, false)) => CellCase::UnderNonTarget,
                None if s => CellCase::SeenFree,
                None => CellCase::Unseen,
            }
        }));
    }

    /// Applies one observation's cases (appendix A: a, b get `-Delta_g`, c
    /// gets `+Delta_g`, d is unchanged) and renormalises.
    pub fn update(&mut self, cases: &[CellCase]) {
        for (((lo, seen), case), usable) in self
            .log_odds
            .iter_mut()
            .zip(self.ever_seen.iter_mut())
            .zip(cases)
            .zip(&self.usable)
        {
            let d = match case {
                CellCase::SeenFree | CellCase::UnderNonTarget => -self.delta_g,
                CellCase::UnderTarget => self.delta_g,
                CellCase::Unseen => continue,
            };
            let before = *lo;
            *lo = (*lo + d).clamp(-self.l_max, self.l_max);
            *seen = true;
            if *usable {
                self.ratio_sum += ratio(*lo) - ratio(before);
            }
        }
        self.rebuild_cdf();
    }

    /// [`Self::ratio_sum`] from scratch (the usable cells changed).
    fn recount_ratios(&mut self) {
        self.ratio_sum = self
            .log_odds
            .iter()
            .zip(&self.usable)
            .filter(|(_, u)| **u)
            .map(|(&lo, _)| ratio(lo))
            .sum();
    }

    fn rebuild_cdf(&mut self) {
        self.cdf.clear();
        let mut acc = 0.0f64;
        for (&lo, &u) in self.log_odds.iter().zip(&self.usable) {
            acc += if u { sigmoid(lo) as f64 } else { 0.0 };
            self.cdf.push(acc);
        }
    }

    /// The normalised probability that the target stands on cell `c`.
    pub fn probability(&self, c: usize) -> f64 {
        let total = self.cdf.last().copied().unwrap_or(1.0);
        if !self.usable[c] {
            return 0.0;
        }
        sigmoid(self.log_odds[c]) as f64 / total
    }

    /// Draws a cell index from the normalised probabilities.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        let total = self.cdf.last().copied().unwrap_or(0.0);
        let u = rng.random::<f64>() * total;
        self.cdf.partition_point(|&c| c <= u).min(self.len() - 1)
    }

    /// The guess object's box on cell `c`: the target's nominal size standing there.
    pub fn guess_box(&self, c: usize, target_size: [f32; 3]) -> OBox {
        let p = self.grid.cells[c].center;
        OBox::new(
            Point3::new(p.x, p.y, p.z + target_size[2] / 2.0),
            0.0,
            nalgebra::Vector3::new(target_size[0], target_size[1], target_size[2]),
        )
    }

    /// Keeps as usable only the cells whose guess box (`target_size`) passes
    /// `keep`; if none would, leaves the grid as it was (a scene where no
    /// position shows whole still has a target to look for).
    pub fn restrict(&mut self, keep: impl Fn(&OBox) -> bool, target_size: [f32; 3]) {
        let kept: Vec<bool> = (0..self.len())
            .map(|c| self.usable[c] && keep(&self.guess_box(c, target_size)))
            .collect();
        if kept.iter().any(|k| *k) {
            self.usable = kept;
            self.rebuild_cdf();
            self.recount_ratios();
        }
    }

    /// Area of the cells the target fits on (m^2).
    pub fn usable_area(&self) -> f32 {
        let r = self.grid.resolution;
        self.usable.iter().filter(|u| **u).count() as f32 * r * r
    }

    /// The mean over usable cells of each one's likelihood ratio, "the
    /// target stands here" against no observation, capped at 1: `exp` of its
    /// log-odds, each view that saw the cell empty multiplying it by
    /// `exp(-Delta_g)` (0.43). The weight of "the target is not among the
    /// detected objects" as evidence of the strength the objects' own
    /// weights take ([`crate::params::TargetWeights::Odds`]: an object seen
    /// once at a low score keeps `exp(-1.4)` = 0.25 of its weight), where
    /// [`Self::unseen_share`] drops a cell at its first empty view; a
    /// pipeline that misses the target in some views needs the softer one
    /// ([`crate::params::GuessShare`]).
    pub fn likelihood_share(&self) -> f32 {
        let usable = self.usable.iter().filter(|u| **u).count().max(1);
        (self.ratio_sum / usable as f64) as f32
    }

    /// Share of cells never seen: the weight of "the target is not among the
    /// detected objects" when the filter reinvigorates particles.
    pub fn unseen_share(&self) -> f32 {
        let usable = self.usable.iter().filter(|u| **u).count().max(1);
        let unseen = self
            .ever_seen
            .iter()
            .zip(&self.usable)
            .filter(|(s, u)| !**s && **u)
            .count();
        unseen as f32 / usable as f32
    }
}

/// A cell's likelihood ratio, "the target stands here" against no
/// observation, from its log-odds: `exp`, capped at 1.
fn ratio(lo: f32) -> f64 {
    f64::from(lo.min(0.0)).exp()
}

/// Whether a cell centre lies in the footprint of `b` and at its base height.
pub fn stands_under(b: &OBox, p: &Point3<f32>) -> bool {
    let l = b.to_local(p);
    l.x.abs() <= b.half.x && l.y.abs() <= b.half.y && (l.z + b.half.z).abs() < 0.05
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use world::Scene;

    fn grid(res: f32) -> GuessGrid {
        let scene = Scene::builtin("hidden_1").unwrap();
        GuessGrid::new(
            SurfaceGrid::new(&scene, res),
            &scene.surfaces,
            scene.target_min_height(),
            0.85,
            10.0,
        )
        .unwrap()
    }

    #[test]
    fn probabilities_start_uniform_over_usable_cells() {
        let g = grid(0.02);
        let usable = g.usable.iter().filter(|u| **u).count();
        assert!(
            usable > 1000,
            "a living room has thousands of 2 cm cells, got {usable}"
        );
        let c = g.usable.iter().position(|u| *u).unwrap();
        assert!((g.probability(c) - 1.0 / usable as f64).abs() < 1e-12);
        let total: f64 = (0..g.len()).map(|c| g.probability(c)).sum();
        assert!((total - 1.0).abs() < 1e-9);
        assert_eq!(g.unseen_share(), 1.0);
        assert!(grid(0.10).len() * 20 < g.len(), "10 cm cells are 25x fewer");
    }

    #[test]
    fn each_case_moves_the_log_odds_the_right_way() {
        let mut g = grid(0.02);
        let mut cases = vec![CellCase::Unseen; g.len()];
        cases[0] = CellCase::SeenFree;
        cases[1] = CellCase::UnderNonTarget;
        cases[2] = CellCase::UnderTarget;
        g.update(&cases);
        assert!((g.log_odds[0] + 0.85).abs() < 1e-6, "case a");
        assert!((g.log_odds[1] + 0.85).abs() < 1e-6, "case b");
        assert!((g.log_odds[2] - 0.85).abs() < 1e-6, "case c");
        assert_eq!(g.log_odds[3], 0.0, "case d");
        assert!(g.ever_seen[0] && g.ever_seen[2] && !g.ever_seen[3]);
        assert!(g.probability(2) > g.probability(3) && g.probability(3) > g.probability(0));
        assert!(g.unseen_share() < 1.0);
    }

    #[test]
    fn the_likelihood_share_scales_each_cell_seen_empty_by_its_ratio() {
        let mut g = grid(0.10);
        assert_eq!(g.likelihood_share(), 1.0);
        let usable: Vec<usize> = (0..g.len()).filter(|&c| g.usable[c]).collect();
        let n = usable.len() as f32;
        // Every usable cell seen empty once: each keeps exp(-0.85).
        let mut cases = vec![CellCase::Unseen; g.len()];
        for &c in &usable {
            cases[c] = CellCase::SeenFree;
        }
        g.update(&cases);
        assert_eq!(g.unseen_share(), 0.0, "every cell seen: ruled out");
        assert!((g.likelihood_share() - (-0.85f32).exp()).abs() < 1e-5);
        // A cell under a reported target adds no more than an unseen one.
        let mut cases = vec![CellCase::Unseen; g.len()];
        cases[usable[0]] = CellCase::UnderTarget;
        g.update(&cases);
        g.update(&cases);
        let want = ((n - 1.0) * (-0.85f32).exp() + 1.0) / n;
        assert!((g.likelihood_share() - want).abs() < 1e-5);
        // Counted afresh (a restriction recounts): the same share.
        g.restrict(|_| true, [0.05, 0.05, 0.05]);
        assert!((g.likelihood_share() - want).abs() < 1e-5);
    }

    #[test]
    fn the_density_share_weighs_the_unseen_cells_by_the_objects_seen() {
        use crate::params::GuessShare;
        let mut g = grid(0.10);
        // Nothing seen: the guess weighs one object, whatever the count.
        assert_eq!(GuessShare::Density.weight(&g, 0), 1.0);
        let usable: Vec<usize> = (0..g.len()).filter(|&c| g.usable[c]).collect();
        let mut cases = vec![CellCase::Unseen; g.len()];
        for &c in &usable[..usable.len() * 4 / 5] {
            cases[c] = CellCase::SeenFree;
        }
        g.update(&cases);
        let u = g.unseen_share();
        assert!((u - 0.2).abs() < 0.01, "a fifth unseen, got {u}");
        assert_eq!(GuessShare::Unseen.weight(&g, 8), u);
        // Eight objects on four fifths of the room: two expected on the
        // fifth left at their density, one with the prior's pull towards
        // one object per room.
        let d = GuessShare::Density.weight(&g, 8);
        assert!(
            (d - u * 9.0 / (2.0 - u)).abs() < 1e-6 && d > 0.9 && d < 1.1,
            "{d}"
        );
        assert!(GuessShare::Density.weight(&g, 2) < d / 2.0);
    }

    #[test]
    fn classify_puts_cells_under_objects_in_cases_b_and_c() {
        let g = grid(0.02);
        let c0 = g.grid.cells[g.usable.iter().position(|u| *u).unwrap() + 200].center;
        let target = OBox::new(
            Point3::new(c0.x, c0.y, c0.z + 0.05),
            0.0,
            Vector3::new(0.1, 0.1, 0.1),
        );
        let seen = vec![true; g.len()];
        let mut cases = Vec::new();
        g.classify(&seen, &[(target, true)], &mut cases);
        let under_t = cases
            .iter()
            .filter(|c| **c == CellCase::UnderTarget)
            .count();
        assert!(
            (16..=36).contains(&under_t),
            "about 5 x 5 cells of 2 cm under a 10 cm box, got {under_t}"
        );
        assert_eq!(cases.iter().filter(|c| **c == CellCase::Unseen).count(), 0);
        g.classify(&seen, &[(target, false)], &mut cases);
        assert_eq!(
            cases
                .iter()
                .filter(|c| **c == CellCase::UnderNonTarget)
                .count(),
            under_t
        );
        let none = vec![false; g.len()];
        g.classify(&none, &[], &mut cases);
        assert!(cases.iter().all(|c| *c == CellCase::Unseen));
    }

    #[test]
    fn sampling_follows_the_probabilities() {
        let mut g = grid(0.02);
        let k = g.usable.iter().position(|u| *u).unwrap() + 7;
        let mut cases = vec![CellCase::SeenFree; g.len()];
        cases[k] = CellCase::UnderTarget;
        for _ in 0..12 {
            g.update(&cases);
        }
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let hits = (0..4000).filter(|_| g.sample(&mut rng) == k).count();
        let p = g.probability(k);
        assert!(
            p > 0.5,
            "one cell at +L_max outweighs thousands at -L_max: p = {p}"
        );
        assert!(
            (hits as f64 / 4000.0 - p).abs() < 0.03,
            "hits {hits}, p {p}"
        );
        assert!((0..200).all(|_| g.usable[g.sample(&mut rng)]));
    }

    #[test]
    fn a_restricted_grid_draws_only_the_cells_it_kept() {
        let mut g = grid(0.02);
        let size = [0.07, 0.07, 0.12];
        let before = g.usable.iter().filter(|u| **u).count();
        // Keep the cells west of the room's middle.
        g.restrict(|b| b.center.x < 2.0, size);
        let after = g.usable.iter().filter(|u| **u).count();
        assert!(after > 0 && after < before, "{after} of {before}");
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        for _ in 0..500 {
            let c = g.sample(&mut rng);
            assert!(g.usable[c] && g.guess_box(c, size).center.x < 2.0);
        }
        let total: f64 = (0..g.len()).map(|c| g.probability(c)).sum();
        assert!((total - 1.0).abs() < 1e-9);
        // A predicate that keeps nothing leaves the grid as it was.
        g.restrict(|_| false, size);
        assert_eq!(g.usable.iter().filter(|u| **u).count(), after);
    }
}
