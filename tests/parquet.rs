//! `plants.parquet` read back with the `parquet` crate's reader: the same columns as
//! `plants.csv`, typed, every cell the CSV's (f64 bit for bit, nulls exactly where the CSV is
//! blank, booleans); and a campaign of more than one row group run in two shards whose
//! boundary is not a row-group boundary merges into the unsharded file, byte for byte.

mod common;

use common::{bin, read_csv};
use edfj_mc::campaign::parquetfile::ROW_GROUP;
use parquet::basic::{Repetition, Type as Physical};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use std::path::Path;

fn run_ok(args: &[&str]) {
    let o = bin().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "edfj-mc {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A short-horizon CPU campaign of `scenario` into `out`.
fn campaign(scenario: &Path, out: &Path, extra: &[&str]) {
    let mut a = vec![
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--backend",
        "cpu",
        "--set",
        "simulation.t_end=0.1",
        "--set",
        "simulation.t_settle=0.05",
    ];
    a.extend_from_slice(extra);
    run_ok(&a);
}

/// What the CSV's blank cells were, counted while comparing.
#[derive(Debug, Default)]
struct Nulls {
    metric: usize,
    t_diverged: usize,
    pass: usize,
}

/// Every cell of `dir/plants.parquet` equals `dir/plants.csv`'s; the schema is the CSV's
/// header with the documented types.
fn assert_parquet_equals_csv(dir: &Path) -> Nulls {
    let (header, rows) = read_csv(&dir.join("plants.csv"));
    let f = std::fs::File::open(dir.join("plants.parquet")).unwrap();
    let r = SerializedFileReader::new(f).unwrap();
    let schema = r.metadata().file_metadata().schema_descr();
    assert_eq!(schema.num_columns(), header.len());
    for (i, name) in header.iter().enumerate() {
        let c = schema.column(i);
        assert_eq!(c.name(), name);
        let want = match name.as_str() {
            "plant" => Physical::INT64,
            "diverged" | "pass" => Physical::BOOLEAN,
            _ => Physical::DOUBLE,
        };
        assert_eq!(c.physical_type(), want, "{name}");
        let metric = edfj_mc::metric::MetricColumn::parse(name).is_some();
        let optional = metric || name == "t_diverged" || name == "pass";
        let rep = c.self_type().get_basic_info().repetition();
        assert_eq!(rep == Repetition::OPTIONAL, optional, "{name}: {rep}");
    }
    let mut nulls = Nulls::default();
    let mut n = 0;
    for (row, csv_row) in r.get_row_iter(None).unwrap().zip(&rows) {
        let row = row.unwrap();
        for ((name, cell), text) in row.get_column_iter().zip(csv_row) {
            let at = || format!("plant {}, {name}: {cell:?} vs `{text}`", csv_row[0]);
            match cell {
                Field::Null => {
                    assert!(text.is_empty(), "{}", at());
                    match name.as_str() {
                        "t_diverged" => nulls.t_diverged += 1,
                        "pass" => nulls.pass += 1,
                        _ => nulls.metric += 1,
                    }
                }
                Field::Long(v) => assert_eq!(&v.to_string(), text, "{}", at()),
                Field::Bool(b) => assert_eq!(&b.to_string(), text, "{}", at()),
                Field::Double(x) => {
                    let y: f64 = text.parse().unwrap_or_else(|_| panic!("{}", at()));
                    assert_eq!(x.to_bits(), y.to_bits(), "{}", at());
                }
                _ => panic!("unexpected cell type: {}", at()),
            }
        }
        n += 1;
    }
    assert_eq!(n, rows.len(), "as many rows as plants.csv");
    assert_eq!(r.metadata().file_metadata().num_rows(), rows.len() as i64);
    nulls
}

#[test]
fn plants_parquet_equals_plants_csv_cell_by_cell() {
    let dir = tempfile::tempdir().unwrap();
    // Some plants diverge (blank metrics and pass = false), the others have a divergence
    // time left blank.
    let div = dir.path().join("div");
    campaign(
        Path::new("scenarios/paper-mc.toml"),
        &div,
        &["--plants", "32", "--set", "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }"],
    );
    let nulls = assert_parquet_equals_csv(&div);
    let metric_cols = edfj_mc::metric::MetricColumn::COUNT;
    assert!(
        nulls.metric > 0
            && nulls.metric.is_multiple_of(metric_cols)
            && nulls.metric < 32 * metric_cols,
        "{nulls:?}"
    );
    assert_eq!(
        nulls.metric / metric_cols + nulls.t_diverged,
        32,
        "{nulls:?}"
    );
    assert_eq!(nulls.pass, 0);

    // Without a [spec], `pass` is blank, so null.
    let text = std::fs::read_to_string("scenarios/paper-mc.toml").unwrap();
    let no_spec = dir.path().join("no-spec.toml");
    std::fs::write(&no_spec, &text[..text.find("[spec]").unwrap()]).unwrap();
    let out = dir.path().join("no-spec");
    campaign(&no_spec, &out, &["--plants", "6"]);
    let nulls = assert_parquet_equals_csv(&out);
    assert_eq!(nulls.pass, 6, "{nulls:?}");
}

#[test]
fn shards_cut_inside_a_row_group_merge_into_the_unsharded_file() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Path::new("scenarios/paper-mc.toml");
    // Two steps per plant: just enough plants for two row groups.
    let n = ROW_GROUP + 300;
    let plants = n.to_string();
    let short = [
        "--plants",
        &plants,
        "--set",
        "simulation.t_end=0.0004",
        "--set",
        "simulation.t_settle=0.0002",
    ];
    let one = dir.path().join("one");
    campaign(scenario, &one, &short);
    let shards: Vec<_> = (0..2).map(|s| dir.path().join(format!("s{s}"))).collect();
    for (s, d) in shards.iter().enumerate() {
        let shard = format!("{s}/2");
        campaign(scenario, d, &[&short[..], &["--shard", &shard]].concat());
    }
    let merged = dir.path().join("merged");
    run_ok(&[
        "merge",
        shards[1].to_str().unwrap(),
        shards[0].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    let groups = |d: &Path| -> Vec<i64> {
        let f = std::fs::File::open(d.join("plants.parquet")).unwrap();
        let r = SerializedFileReader::new(f).unwrap();
        r.metadata()
            .row_groups()
            .iter()
            .map(|g| g.num_rows())
            .collect()
    };
    let (g, half) = (ROW_GROUP as i64, (n / 2) as i64);
    assert_eq!(groups(&one), [g, 300]);
    assert_eq!(groups(&shards[0]), [half], "plants 0..{half}");
    assert_eq!(
        groups(&shards[1]),
        [g - half, n as i64 - g],
        "plants {half}..{g} and {g}..{n}"
    );
    for f in ["plants.parquet", "plants.csv"] {
        assert!(
            std::fs::read(one.join(f)).unwrap() == std::fs::read(merged.join(f)).unwrap(),
            "{f}: merged shards differ from the unsharded run"
        );
    }
}
