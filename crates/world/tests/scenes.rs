use world::*;

#[test]
fn builtins_load() {
    for n in Scene::builtin_names() {
        if let Err(e) = Scene::builtin(n) {
            panic!("{e}");
        }
    }
}
