//! `sa.variant` and the switches it stands for, in the resolved config.

use super::*;
use skill_action::{SaUpdate, SaVariant};

fn with(sets: &[&str]) -> TrainConfig {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    TrainConfig::load(TrainConfig::default(), None, &sets).unwrap()
}

#[test]
fn sa_variant_key_sets_the_same_switches_as_the_library_variant() {
    for (name, v) in [
        ("paper", SaVariant::Paper),
        ("released", SaVariant::Released),
    ] {
        let cfg = with(&[&format!("sa.variant={name}"), "sa.embed_dim=20"]);
        let lib = SaConfig {
            embed_dim: 20,
            ..SaConfig::default()
        }
        .with_variant(v);
        assert_eq!(cfg.sa, lib, "{name}");
    }
    assert_ne!(with(&["sa.variant=released"]).sa, SaConfig::default());
}

#[test]
fn an_explicit_switch_overrides_the_variant_wherever_it_is_given() {
    for sets in [
        ["sa.update=joint", "sa.variant=released"],
        ["sa.variant=released", "sa.update=joint"],
    ] {
        let cfg = with(&sets);
        assert_eq!(cfg.sa.update, SaUpdate::Joint);
        assert!(cfg.sa.detach_context, "{sets:?}");
    }
    // In a file, where keys come sorted, likewise.
    let dir = std::env::temp_dir().join(format!("sa-variant-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("c.toml");
    std::fs::write(&file, "[sa]\nupdate = \"joint\"\nvariant = \"released\"\n").unwrap();
    let cfg = TrainConfig::load(TrainConfig::default(), Some(&file), &[]).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(cfg.sa.update, SaUpdate::Joint);
    assert!(cfg.sa.state_dependent_std);
}
