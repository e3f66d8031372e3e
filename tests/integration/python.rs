//! The NumPy checks of tests/python/check_outputs.py (`--out-float` read
//! back in NumPy; `--blend maximum` against NumPy's max projection), run
//! with the venv scripts/setup.sh makes at .venv.

use std::path::Path;
use std::process::Command;

use crate::common::files;

#[test]
fn numpy_reads_the_float_image_and_checks_the_maximum_projection() {
    let root = env!("CARGO_MANIFEST_DIR");
    let python = Path::new(root).join(".venv/bin/python");
    assert!(
        python.exists(),
        "no {}: scripts/setup.sh makes it (a venv with NumPy and Pillow)",
        python.display()
    );
    let out = Command::new(&python)
        .arg(Path::new(root).join("tests/python/check_outputs.py"))
        .arg(env!("CARGO_BIN_EXE_voxcast"))
        .arg(Path::new(root).join("../shared/data/engine.nrrd"))
        .arg(files::scratch_dir("python"))
        .output()
        .expect("the venv's python runs");
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{printed}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    print!("{printed}");
}
