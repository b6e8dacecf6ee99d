//! Our Parquet files, read by other tools: pyarrow and polars (installed with pip into
//! target/pydeps when missing).

use crate::util::{pipeline, python, repo};

#[test]
fn pyarrow_and_polars_read_the_outputs() {
    let out = tempfile::tempdir().unwrap();
    let r = pipeline(
        &repo(),
        &["run", "--out", out.path().to_str().unwrap(), "--progress", "none"],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    let script = r#"
import sys, json, pyarrow.parquet as pq, polars as pl
base = sys.argv[1] + "/sessions/val_cm/"
rec = pq.read_table(base + "records.parquet")
meta = pq.read_metadata(base + "records.parquet").metadata
assert rec.schema.field("x_mm").metadata[b"unit"] == b"mm", rec.schema.field("x_mm").metadata
assert json.loads(meta[b"pipeline.units"])["time_s"] == "s"
counts = json.loads(meta[b"pipeline.parse_counts"])
assert counts["records"] == rec.num_rows
assert meta[b"pipeline.source.path"] == b"../sample_sessions/val_cm.log.zst", meta[b"pipeline.source.path"]
df = pl.read_parquet(base + "frames.parquet")
assert df.height > 1000 and "s4_qz" in df.columns
assert df["frame"].is_sorted()
d = pl.read_parquet(base + "diagnostics.parquet")
assert set(d.columns) >= {"line", "reason", "detail", "defect"}
q = (rec.column("qw").to_numpy() ** 2 + rec.column("qx").to_numpy() ** 2 + rec.column("qy").to_numpy() ** 2 + rec.column("qz").to_numpy() ** 2)
assert abs(q - 1).max() < 1e-12
print("ok", rec.num_rows, df.height, d.height)
"#;
    let o = python().arg("-c").arg(script).arg(out.path()).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && stdout.starts_with("ok"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
