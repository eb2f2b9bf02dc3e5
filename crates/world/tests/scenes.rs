use world::analysis::target_coverage;
use world::*;

#[test]
fn builtins_load() {
    for n in Scene::builtin_names() {
        if let Err(e) = Scene::builtin(n) {
            panic!("{e}");
        }
    }
}

#[test]
fn builtins_are_hard_but_fair() {
    let mut failures = Vec::new();
    for n in Scene::builtin_names() {
        let s = Scene::builtin(n).expect("loads");
        let c = target_coverage(&s);
        println!(
            "{n}: start {:08b} ({} cells), no removal {:08b}, with removal {:08b}, removable {:?}",
            c.start,
            c.start.count_ones(),
            c.without_removal,
            c.with_removal,
            c.removable
        );
        if c.start == 0xFF {
            failures.push(format!("{n}: the target is fully visible from the start"));
        }
        if c.with_removal != 0xFF {
            failures.push(format!("{n}: cells {:08b} are never seen", !c.with_removal));
        }
        if n.starts_with("hidden") && c.start != 0 {
            failures.push(format!(
                "{n}: hidden scenes should show nothing of the target at the start, got {:08b}",
                c.start
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The held-out tuning scenes (`scenarios/tuning/`) load and are fair: every
/// target cell is seen from some configuration, after removals.
#[test]
fn tuning_scenes_load_and_are_fair() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/tuning");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("scenarios/tuning") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scene::from_path(&path).unwrap_or_else(|e| panic!("{e}"));
            let c = target_coverage(&s);
            assert_eq!(c.with_removal, 0xFF, "{}: cells never seen", path.display());
            assert_ne!(
                c.start,
                0xFF,
                "{}: target in full view at the start",
                path.display()
            );
            n += 1;
        }
    }
    assert!(n >= 6, "{n} tuning scenes");
}

/// No surface's workspace reaches the ceiling: points of the ceiling over a
/// tall cabinet are not objects (graspable_target's fridge reached 2.8 m in
/// a 2.5 m room, and the point cloud reported its ceiling as eight objects).
#[test]
fn no_surface_clearance_reaches_the_ceiling() {
    let mut capped = 0;
    for name in Scene::builtin_names() {
        let scene = Scene::builtin(name).unwrap();
        for s in &scene.surfaces {
            let top = s.z + s.clearance;
            assert!(
                top <= scene.room.height - world::scene::CEILING_MARGIN + 1e-5,
                "{name}: {} reaches {top} m under a {} m ceiling",
                s.name,
                scene.room.height
            );
            if top > scene.room.height - world::scene::CEILING_MARGIN - 1e-5 {
                capped += 1;
            }
        }
    }
    assert!(capped > 0, "no built-in surface needed the cap");
}
