//! Every study in `configs/` parses and validates; the committed schemas match the types.

use crate::util::{real_data, repo};

#[test]
fn every_config_is_a_valid_study() {
    let have_real = real_data().is_some();
    let mut n = 0;
    for e in std::fs::read_dir(repo().join("configs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "yaml") {
            continue;
        }
        n += 1;
        let loaded = pipeline::config::load::load(&p).unwrap_or_else(|e| panic!("{}:\n{}", p.display(), e.render()));
        let real = p.file_name().unwrap().to_string_lossy().starts_with("real-");
        if !real || have_real {
            assert!(
                loaded.file_problems.is_empty(),
                "{}: {:?}",
                p.display(),
                loaded.file_problems
            );
        }
        assert!(
            !loaded.study.sessions.is_empty() || (real && !have_real),
            "{}",
            p.display()
        );
    }
    assert!(n >= 3, "configs/ holds {n} studies");
}

#[test]
fn embedded_default_study_is_configs_default_yaml() {
    let text = std::fs::read_to_string(repo().join("configs/default.yaml")).unwrap();
    assert_eq!(text, pipeline::config::load::DEFAULT_STUDY);
    // and its object is the simulator's tetrahedron
    let loaded = pipeline::config::load::load(&repo().join("configs/default.yaml")).unwrap();
    let object = loaded.study.object.unwrap();
    let sim = pipeline::simulate::session::tetrahedron(200.0);
    for (a, b) in object.stations.iter().zip(&sim.stations) {
        assert_eq!(a.station, b.station);
        assert!((a.t - b.t).norm() < 1e-5, "{a:?} {b:?}");
        assert!(pipeline::common::geometry::angle_deg(&(a.r.inverse() * b.r)) < 1e-9);
    }
}

#[test]
fn committed_schemas_do_not_drift() {
    for (name, text) in pipeline::schemas::all() {
        let path = repo().join("schemas").join(&name);
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == text,
            "schemas/{name} is out of date: run `cargo run -- schemas`"
        );
    }
}
