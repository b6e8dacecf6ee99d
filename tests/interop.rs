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
assert df.height > 1000 and "s4_record" in df.columns
assert df["frame"].is_sorted()
d = pl.read_parquet(base + "diagnostics.parquet")
assert set(d.columns) >= {"line", "reason", "detail", "defect"}
reported = json.loads(meta.get(b"pipeline.quaternion_reported", b"[]"))
q = (rec.column("qw").to_numpy() ** 2 + rec.column("qx").to_numpy() ** 2 + rec.column("qy").to_numpy() ** 2 + rec.column("qz").to_numpy() ** 2)
# unit quaternions, or as the tracker reported them (four decimals)
assert abs(q - 1).max() < (2e-3 if reported else 1e-12), (reported, abs(q - 1).max())
# the README's joins: a station's pose in each frame, the pair errors before and after
# correction with each frame's fate
records = pl.read_parquet(base + "records.parquet")
s4 = df.join(records, left_on="s4_record", right_on="record", how="left")
assert s4.height == df.height and s4["x_mm"].null_count() == 0
assert (s4["frame"] == df["frame"]).all()
variant = sys.argv[1] + "/variants/default/sessions/val_cm/"
before = pl.read_parquet(base + "pair-errors-interpolate.parquet")
after = pl.read_parquet(variant + "pairs.parquet")
fate = pl.read_parquet(variant + "selection.parquet")
errors = before.join(after, on=["session", "frame", "pair"]).join(fate, on=["session", "frame"])
assert errors.height == before.height == after.height
assert set(errors["status"].unique()) >= {"kept"}
corrected = pl.read_parquet(variant + "corrected.parquet") if __import__("os").path.exists(variant + "corrected.parquet") else None
if corrected is not None:
    both = records.join(corrected, on=["session", "record"])
    assert both.height == records.height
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
