//! Tag (Pineau et al. 2003), as `BENCHMARKS.md` defines it and the POMCP and
//! DESPOT codes implement it.
//!
//! The map is a 5 x 10 grid, rows counted from the top: rows 0-2 have only
//! columns 5-7 free (`#####...##`), rows 3-4 are fully free: 29 cells,
//! numbered row-major from the top left. North decreases the row.

use pomdp::util::{Preferred, uniform_index};
use pomdp::{Pomdp, Step};
use rand::{Rng, RngExt};

/// Free cells.
pub const CELLS: usize = 29;
/// The observation "robot and opponent share a cell".
pub const SAME_CELL: u8 = CELLS as u8;
/// The reward of a successful tag (the episode ends); a failed one costs
/// as much.
pub const TAG_REWARD: f64 = 10.0;
/// The cost of a move.
pub const MOVE_COST: f64 = -1.0;

const ROWS: usize = 5;
const COLS: usize = 10;
const NO_CELL: u8 = u8::MAX;

/// An action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TagAction {
    North,
    South,
    East,
    West,
    Tag,
}

const MOVES: [TagAction; 4] = [
    TagAction::North,
    TagAction::South,
    TagAction::East,
    TagAction::West,
];

/// One particle: the robot's and the opponent's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TagState {
    pub robot: u8,
    pub opponent: u8,
}

/// The Tag problem: the map and its move table.
#[derive(Clone, Debug)]
pub struct Tag {
    coords: Vec<(u8, u8)>,
    /// `next[cell][action]` for N, S, E, W, Tag (in [`TagAction`]'s order):
    /// the cell itself when blocked or tagging. A lookup: a `match` on the
    /// action compiled to an indirect jump that random rollouts mispredict.
    next: Vec<[u8; 5]>,
    /// `flee[robot * CELLS + opponent][k]`: where the opponent goes when the
    /// uniform draw falls in the `k`-th fifth of [0, 1) ([`Tag::flee_rule`]),
    /// so that a step is a lookup, not a chain of unpredictable branches.
    flee: Vec<[u8; 5]>,
    /// `chase[robot * CELLS + opponent]`: the preferred actions
    /// ([`Tag::chase_rule`]) and how many there are, looked up per rollout step.
    chase: Vec<([TagAction; 4], u8)>,
}

impl Default for Tag {
    fn default() -> Self {
        Self::new()
    }
}

impl Tag {
    /// The standard map.
    pub fn new() -> Self {
        let free = |r: usize, c: usize| r >= 3 || (5..=7).contains(&c);
        let mut index = [[NO_CELL; COLS]; ROWS];
        let mut coords = Vec::new();
        for (r, row) in index.iter_mut().enumerate() {
            for (c, slot) in row.iter_mut().enumerate() {
                if free(r, c) {
                    *slot = coords.len() as u8;
                    coords.push((c as u8, r as u8));
                }
            }
        }
        let at = |c: i32, r: i32| {
            if (0..COLS as i32).contains(&c) && (0..ROWS as i32).contains(&r) {
                index[r as usize][c as usize]
            } else {
                NO_CELL
            }
        };
        let next = coords
            .iter()
            .enumerate()
            .map(|(i, &(c, r))| {
                let (c, r) = (i32::from(c), i32::from(r));
                let step = |dc, dr| match at(c + dc, r + dr) {
                    NO_CELL => i as u8,
                    j => j,
                };
                [step(0, -1), step(0, 1), step(1, 0), step(-1, 0), i as u8]
            })
            .collect();
        let mut tag = Self {
            coords,
            next,
            flee: Vec::new(),
            chase: Vec::new(),
        };
        tag.flee = (0..CELLS * CELLS)
            .map(|i| {
                let (r, o) = ((i / CELLS) as u8, (i % CELLS) as u8);
                std::array::from_fn(|k| tag.flee_rule(r, o, 0.1 + 0.2 * k as f64))
            })
            .collect();
        tag.chase = (0..CELLS * CELLS)
            .map(|i| {
                let s = TagState {
                    robot: (i / CELLS) as u8,
                    opponent: (i % CELLS) as u8,
                };
                let mut out = ([TagAction::Tag; 4], 0u8);
                tag.chase_rule(&s, |a| {
                    out.0[usize::from(out.1)] = a;
                    out.1 += 1;
                });
                out
            })
            .collect();
        tag
    }

    /// `(column, row)` of a cell.
    pub fn coords(&self, cell: u8) -> (u8, u8) {
        self.coords[usize::from(cell)]
    }

    /// The cell at `(column, row)`, if free.
    pub fn cell(&self, col: u8, row: u8) -> Option<u8> {
        self.coords
            .iter()
            .position(|&x| x == (col, row))
            .map(|i| i as u8)
    }

    /// Number of free cells.
    pub fn n_cells(&self) -> usize {
        self.coords.len()
    }

    /// Where a move from `cell` leads (itself when blocked).
    #[inline]
    pub fn moved(&self, cell: u8, a: TagAction) -> u8 {
        self.next[usize::from(cell)][a as usize]
    }

    /// The opponent's move away from the robot: per axis where they differ,
    /// a step away with probability 0.4; where they share the coordinate, a
    /// step either way with 0.2 each; it stays with 0.2; blocked steps stay.
    #[inline]
    pub fn opponent_move<R: Rng + ?Sized>(&self, robot: u8, opponent: u8, rng: &mut R) -> u8 {
        let u = rng.random::<f64>();
        // the fifth of [0, 1) that `u` falls in, by the rule's own thresholds
        let k = usize::from(u >= 0.2)
            + usize::from(u >= 0.4)
            + usize::from(u >= 0.6)
            + usize::from(u >= 0.8);
        self.flee[usize::from(robot) * CELLS + usize::from(opponent)][k]
    }

    /// [`Self::opponent_move`] for the draw `u`: below 0.4 along x, below 0.8
    /// along y, else stay.
    fn flee_rule(&self, robot: u8, opponent: u8, u: f64) -> u8 {
        let (rc, rr) = self.coords(robot);
        let (oc, or) = self.coords(opponent);
        let dir = if u < 0.4 {
            match oc.cmp(&rc) {
                core::cmp::Ordering::Greater => TagAction::East,
                core::cmp::Ordering::Less => TagAction::West,
                core::cmp::Ordering::Equal if u < 0.2 => TagAction::East,
                core::cmp::Ordering::Equal => TagAction::West,
            }
        } else if u < 0.8 {
            match or.cmp(&rr) {
                core::cmp::Ordering::Greater => TagAction::South,
                core::cmp::Ordering::Less => TagAction::North,
                core::cmp::Ordering::Equal if u < 0.6 => TagAction::North,
                core::cmp::Ordering::Equal => TagAction::South,
            }
        } else {
            return opponent;
        };
        self.moved(opponent, dir)
    }

    fn manhattan(&self, a: u8, b: u8) -> u32 {
        let (ac, ar) = self.coords(a);
        let (bc, br) = self.coords(b);
        u32::from(ac.abs_diff(bc)) + u32::from(ar.abs_diff(br))
    }

    /// Preferred: tag when co-located, else the moves that bring the robot
    /// closer (Manhattan) to this particle's opponent; the lookup of
    /// [`Self::chase_rule`].
    #[inline]
    fn for_each_preferred(&self, s: &TagState, mut f: impl FnMut(TagAction)) {
        let (acts, n) = &self.chase[usize::from(s.robot) * CELLS + usize::from(s.opponent)];
        for &a in &acts[..usize::from(*n)] {
            f(a);
        }
    }

    /// The preferred actions in [`MOVES`] order (at most 2 moves bring the
    /// robot closer; one tag when co-located).
    fn chase_rule(&self, s: &TagState, mut f: impl FnMut(TagAction)) {
        if s.robot == s.opponent {
            f(TagAction::Tag);
            return;
        }
        let d = self.manhattan(s.robot, s.opponent);
        for a in MOVES {
            if self.manhattan(self.moved(s.robot, a), s.opponent) < d {
                f(a);
            }
        }
    }
}

impl Pomdp for Tag {
    type State = TagState;
    type Action = TagAction;
    type Obs = u8;

    fn discount(&self) -> f64 {
        0.95
    }

    fn actions(&self, _s: &TagState, _depth: u32, out: &mut Vec<TagAction>) {
        out.extend_from_slice(&[
            TagAction::North,
            TagAction::South,
            TagAction::East,
            TagAction::West,
            TagAction::Tag,
        ]);
    }

    /// Tag: +10 and terminal when co-located, else -10; moves cost 1. Then
    /// (unless terminal) the opponent moves away from the robot's old cell,
    /// the robot moves, and the robot observes its cell or `SAME_CELL`.
    fn step<R: Rng + ?Sized>(&self, s: &mut TagState, a: TagAction, rng: &mut R) -> Step<u8> {
        // one rarely taken branch (a successful tag); the rest are selects
        let tag = a == TagAction::Tag;
        if tag & (s.robot == s.opponent) {
            return Step {
                obs: SAME_CELL,
                reward: TAG_REWARD,
                terminal: true,
            };
        }
        let reward = if tag { -TAG_REWARD } else { MOVE_COST };
        s.opponent = self.opponent_move(s.robot, s.opponent, rng);
        s.robot = self.moved(s.robot, a);
        let obs = if s.robot == s.opponent {
            SAME_CELL
        } else {
            s.robot
        };
        Step {
            obs,
            reward,
            terminal: false,
        }
    }

    /// The robot's cell, or `SAME_CELL` (one past the last cell).
    fn obs_index(&self, o: &u8) -> Option<usize> {
        Some(usize::from(*o))
    }

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> TagState {
        let robot = uniform_index(rng, CELLS) as u8;
        let opponent = uniform_index(rng, CELLS) as u8;
        TagState { robot, opponent }
    }

    fn preferred_actions(&self, s: &TagState, _depth: u32, out: &mut Vec<TagAction>) {
        self.for_each_preferred(s, |a| out.push(a));
    }

    /// Uniform among the preferred actions (chase the opponent), else legal.
    fn rollout_action<R: Rng + ?Sized>(
        &self,
        s: &TagState,
        _depth: u32,
        legal: &[TagAction],
        rng: &mut R,
    ) -> TagAction {
        let mut p = Preferred::<_, 5>::new(TagAction::Tag);
        self.for_each_preferred(s, |a| p.push(a));
        p.draw_or(legal, rng)
    }

    /// The robot's cell is known from the observation (or, after
    /// `SAME_CELL`, from any survivor); the opponent is a survivor's
    /// opponent nudged to a random neighbour, kept consistent with the
    /// observation; with no survivor, uniform over the other cells.
    fn reinvigorate<R: Rng + ?Sized>(
        &self,
        survivors: &[TagState],
        _a: TagAction,
        o: &u8,
        rng: &mut R,
    ) -> Option<TagState> {
        let survivor =
            (!survivors.is_empty()).then(|| survivors[uniform_index(rng, survivors.len())]);
        if *o == SAME_CELL {
            return survivor.map(|s| TagState {
                robot: s.robot,
                opponent: s.robot,
            });
        }
        let robot = *o;
        if usize::from(robot) >= CELLS {
            return None;
        }
        let opponent = match survivor {
            Some(s) => {
                let nudged = self.moved(s.opponent, MOVES[uniform_index(rng, 4)]);
                if nudged != robot { nudged } else { s.opponent }
            }
            None => {
                let k = uniform_index(rng, CELLS - 1) as u8;
                if k >= robot { k + 1 } else { k }
            }
        };
        (opponent != robot).then_some(TagState { robot, opponent })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64Mcg;

    /// The lookup moves the opponent where the rule does, for every pair of
    /// cells and draws on both sides of each threshold.
    #[test]
    fn the_flee_table_is_the_rule() {
        use crate::Fixed;
        let t = Tag::new();
        let mut checked = 0;
        for bits in
            [0u64, 1 << 11, u64::MAX]
                .into_iter()
                .chain([0.2f64, 0.4, 0.6, 0.8].iter().flat_map(|&x| {
                    // the draws just below and at each threshold (rand's f64 is the top 53 bits / 2^53)
                    let at = (x * (1u64 << 53) as f64) as u64;
                    [at - 1, at, at + 1].map(|m| m << 11)
                }))
        {
            let u = Fixed(bits).random::<f64>();
            for r in 0..CELLS as u8 {
                for o in 0..CELLS as u8 {
                    assert_eq!(
                        t.opponent_move(r, o, &mut Fixed(bits)),
                        t.flee_rule(r, o, u),
                        "{r} {o} {u}"
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 15 * CELLS * CELLS);
    }

    #[test]
    fn map_has_29_cells_in_the_right_places() {
        let t = Tag::new();
        assert_eq!(t.n_cells(), 29);
        for r in 0..3 {
            for c in 0..10 {
                assert_eq!(t.cell(c, r).is_some(), (5..=7).contains(&c), "({c}, {r})");
            }
        }
        for r in 3..5 {
            for c in 0..10 {
                assert!(t.cell(c, r).is_some());
            }
        }
        // Blocked moves stay; open ones move.
        let c = t.cell(0, 3).unwrap();
        assert_eq!(t.moved(c, TagAction::North), c);
        assert_eq!(t.moved(c, TagAction::West), c);
        assert_eq!(t.moved(c, TagAction::South), t.cell(0, 4).unwrap());
        let c = t.cell(5, 0).unwrap();
        assert_eq!(t.moved(c, TagAction::West), c);
        assert_eq!(t.moved(c, TagAction::East), t.cell(6, 0).unwrap());
    }

    fn frequencies(t: &Tag, robot: (u8, u8), opp: (u8, u8), n: usize) -> Vec<(u8, f64)> {
        let mut rng = Pcg64Mcg::new(11);
        let (r, o) = (
            t.cell(robot.0, robot.1).unwrap(),
            t.cell(opp.0, opp.1).unwrap(),
        );
        let mut counts = vec![0usize; CELLS];
        for _ in 0..n {
            counts[usize::from(t.opponent_move(r, o, &mut rng))] += 1;
        }
        counts
            .iter()
            .enumerate()
            .filter(|x| *x.1 > 0)
            .map(|(c, &k)| (c as u8, k as f64 / n as f64))
            .collect()
    }

    fn assert_dist(t: &Tag, got: &[(u8, f64)], want: &[((u8, u8), f64)]) {
        assert_eq!(got.len(), want.len(), "{got:?}");
        for &(cell, p) in want {
            let c = t.cell(cell.0, cell.1).unwrap();
            let g = got.iter().find(|x| x.0 == c).map_or(0.0, |x| x.1);
            assert!((g - p).abs() < 0.01, "cell {cell:?}: {g} vs {p}");
        }
    }

    #[test]
    fn opponent_moves_away_with_published_probabilities() {
        let t = Tag::new();
        let n = 100_000;
        // Differs on both axes: east 0.4, north (away from row 4) 0.4, stay 0.2.
        let got = frequencies(&t, (2, 4), (6, 3), n);
        assert_dist(&t, &got, &[((7, 3), 0.4), ((6, 2), 0.4), ((6, 3), 0.2)]);
        // Same column: east 0.2, west 0.2; north 0.4; stay 0.2.
        let got = frequencies(&t, (6, 4), (6, 3), n);
        assert_dist(
            &t,
            &got,
            &[((7, 3), 0.2), ((5, 3), 0.2), ((6, 2), 0.4), ((6, 3), 0.2)],
        );
        // Cornered at (9, 3): east and north blocked: stays 0.8, south 0.2.
        let got = frequencies(&t, (0, 3), (9, 3), n);
        assert_dist(&t, &got, &[((9, 3), 0.8), ((9, 4), 0.2)]);
    }

    #[test]
    fn rewards_and_observations() {
        let t = Tag::new();
        let mut rng = Pcg64Mcg::new(1);
        let c = t.cell(3, 4).unwrap();
        let mut s = TagState {
            robot: c,
            opponent: c,
        };
        let st = t.step(&mut s, TagAction::Tag, &mut rng);
        assert_eq!(
            (st.reward, st.terminal, st.obs),
            (TAG_REWARD, true, SAME_CELL)
        );
        let far = t.cell(9, 3).unwrap();
        let mut s = TagState {
            robot: c,
            opponent: far,
        };
        let st = t.step(&mut s, TagAction::Tag, &mut rng);
        assert_eq!(
            (st.reward, st.terminal, st.obs, s.robot),
            (-TAG_REWARD, false, c, c)
        );
        let st = t.step(&mut s, TagAction::North, &mut rng);
        assert_eq!((st.reward, st.obs), (MOVE_COST, t.cell(3, 3).unwrap()));
        // Moving onto the opponent's (unmoving, cornered) cell observes SAME_CELL.
        let mut hits = 0;
        for _ in 0..1000 {
            let mut s = TagState {
                robot: t.cell(8, 3).unwrap(),
                opponent: far,
            };
            let st = t.step(&mut s, TagAction::East, &mut rng);
            hits += usize::from(st.obs == SAME_CELL);
            assert_eq!(st.obs == SAME_CELL, s.robot == s.opponent);
        }
        assert!((700..900).contains(&hits), "{hits}");
    }

    #[test]
    fn empty_node_after_same_cell_keeps_the_robot_cell() {
        use pomdp::{Belief, BeliefUpdater, ParticleFilter};
        let t = Tag::new();
        let mut rng = Pcg64Mcg::new(5);
        let robot = t.cell(2, 4).unwrap();
        let far = t.cell(9, 3).unwrap();
        let prev = Belief {
            particles: vec![
                TagState {
                    robot,
                    opponent: far
                };
                20
            ],
        };
        // Rejection cannot explain SAME_CELL (the opponent is 7 cells away).
        let mut filter = ParticleFilter {
            particles: 50,
            rejection_tries: 100,
        };
        let (b, st) = filter.update(&t, &prev, &[], TagAction::East, &SAME_CELL, &mut rng);
        assert_eq!((st.prior, st.rejection, st.reinvigorated), (0, 0, 50));
        let moved = t.moved(robot, TagAction::East);
        assert!(
            b.particles
                .iter()
                .all(|s| s.robot == moved && s.opponent == moved)
        );
    }

    #[test]
    fn reinvigoration_is_consistent_with_the_observation() {
        let t = Tag::new();
        let mut rng = Pcg64Mcg::new(2);
        let robot = t.cell(2, 4).unwrap();
        for _ in 0..200 {
            let s = t
                .reinvigorate(&[], TagAction::North, &robot, &mut rng)
                .unwrap();
            assert_eq!(s.robot, robot);
            assert_ne!(s.opponent, robot);
        }
        let surv = [TagState {
            robot: 4,
            opponent: 4,
        }];
        assert_eq!(
            t.reinvigorate(&surv, TagAction::Tag, &SAME_CELL, &mut rng),
            Some(surv[0])
        );
        assert_eq!(
            t.reinvigorate(&[], TagAction::Tag, &SAME_CELL, &mut rng),
            None
        );
    }
}
