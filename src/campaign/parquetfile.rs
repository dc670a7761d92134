//! `plants.parquet`: the rows of `plants.csv` as a Parquet table, written by stage 1 of the
//! aggregation ([`super::rows`]) beside `plants.csv`, from the same numbers.
//!
//! One column per column of `plants.csv`, same names, same order ([`table::columns`]); the
//! type follows from the column's [`ColumnKind`]:
//!
//! | kind | Parquet type | null where `plants.csv` is blank |
//! | --- | --- | --- |
//! | `plant` | `INT64`, required | never blank |
//! | sampled parameter | `DOUBLE`, required | never blank |
//! | metric column | `DOUBLE`, optional | a diverged plant |
//! | `diverged` | `BOOLEAN`, required | never blank |
//! | `t_diverged` | `DOUBLE`, optional | a plant that did not diverge |
//! | `pass` | `BOOLEAN`, optional | every plant when there is no `[spec]` |
//!
//! A `DOUBLE` holds the very `f64` that `plants.csv` prints in shortest round-trip form, so
//! parsing the CSV cell gives the same bits.
//!
//! Encoding: `DOUBLE` columns `BYTE_STREAM_SPLIT`, `plant` `DELTA_BINARY_PACKED`, booleans
//! `PLAIN`, no dictionaries; every page compressed with one codec, gzip ([`GZIP_LEVEL`]:
//! the deflate code is already in the build, for PNG; random `f64` mantissas compress little
//! whatever the codec, their exponent bytes a lot once split); version-1 data pages; page statistics and page indexes as the `parquet` crate writes
//! them by default; no bloom filters.
//!
//! Row groups end at global plant indices that are multiples of [`ROW_GROUP`] (and at the
//! end of the file), whatever the chunks, shards or inputs the rows came from; a row group
//! is written as soon as its last row arrives, so at most one row group is held in memory
//! (≈ 8 bytes per cell). The writer has no clock and no randomness: the same rows give the
//! same bytes, so a merge of shards gives the same file as the unsharded run.

use super::error::{io, CampaignError};
use super::table::{self, ColumnKind};
use crate::metric::MetricColumn;
use parquet::basic::{
    Compression, ConvertedType, Encoding, GzipLevel, Repetition, Type as Physical,
};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DataType, DoubleType, Int64Type};
use parquet::errors::ParquetError;
use parquet::file::properties::{WriterProperties, WriterVersion};
use parquet::file::writer::{SerializedFileWriter, SerializedRowGroupWriter};
use parquet::schema::types::{ColumnPath, Type};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The file's name in a campaign's output.
pub const FILE: &str = "plants.parquet";
/// Plants per row group: row groups end at global plant indices that are multiples of it.
pub const ROW_GROUP: usize = 1 << 16;
/// The gzip (deflate) level of every page: the fastest; higher levels gain about 1 %.
pub const GZIP_LEVEL: u32 = 1;

/// Appends numeric column `c`'s values of a row group to the vector given
/// ([`PlantsParquet::write_columns`]).
pub type NumberColumn<'a> = dyn FnMut(usize, &mut Vec<f64>) -> Result<(), CampaignError> + 'a;

/// The rows of one row group, column by column, until it is written.
#[derive(Default)]
struct Group {
    plant: Vec<i64>,
    /// A `saltelli` campaign's `design` tags and `base` rows (empty otherwise).
    design: Vec<ByteArray>,
    base: Vec<i64>,
    /// The sampled parameters, then the metric columns (a metric only for plants that did
    /// not diverge: the others are null).
    numbers: Vec<Vec<f64>>,
    diverged: Vec<bool>,
    t_diverged: Vec<Option<f64>>,
    pass: Vec<Option<bool>>,
}

/// `plants.parquet` being written, one row at a time in plant order.
pub struct PlantsParquet {
    path: PathBuf,
    writer: SerializedFileWriter<BufWriter<File>>,
    kinds: Vec<ColumnKind>,
    n_params: usize,
    group_rows: usize,
    group: Group,
}

fn parquet_err(p: &Path) -> impl Fn(ParquetError) -> CampaignError + '_ {
    move |e| CampaignError::Io(p.to_path_buf(), std::io::Error::other(e.to_string()))
}

impl PlantsParquet {
    /// Creates `path` for a table with these sampled columns (and the `design` and `base`
    /// columns of a `saltelli` campaign when `design`).
    pub fn create(
        path: &Path,
        param_columns: &[String],
        design: bool,
    ) -> Result<Self, CampaignError> {
        Self::with_row_group(path, param_columns, design, ROW_GROUP)
    }

    /// [`create`](Self::create) with row groups of `group_rows` plants (tests use small ones).
    fn with_row_group(
        path: &Path,
        param_columns: &[String],
        design: bool,
        group_rows: usize,
    ) -> Result<Self, CampaignError> {
        let columns = table::columns_with_design(param_columns, design);
        let err = parquet_err(path);
        let fields = columns
            .iter()
            .map(|(name, kind)| {
                let (physical, repetition) = parquet_type(*kind);
                let text = (*kind == ColumnKind::Design).then_some(ConvertedType::UTF8);
                Type::primitive_type_builder(name, physical)
                    .with_repetition(repetition)
                    .with_converted_type(text.unwrap_or(ConvertedType::NONE))
                    .build()
                    .map(Arc::new)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(&err)?;
        let schema = Type::group_type_builder("schema")
            .with_fields(fields)
            .build()
            .map_err(&err)?;
        let level = GzipLevel::try_new(GZIP_LEVEL).map_err(&err)?;
        let mut props = WriterProperties::builder()
            .set_writer_version(WriterVersion::PARQUET_1_0)
            .set_compression(Compression::GZIP(level))
            .set_dictionary_enabled(false);
        for (name, kind) in &columns {
            let encoding = match parquet_type(*kind).0 {
                Physical::DOUBLE => Encoding::BYTE_STREAM_SPLIT,
                Physical::INT64 => Encoding::DELTA_BINARY_PACKED,
                _ => Encoding::PLAIN,
            };
            props = props.set_column_encoding(ColumnPath::from(name.as_str()), encoding);
        }
        let file = File::create(path).map_err(io(path))?;
        let writer = SerializedFileWriter::new(
            BufWriter::with_capacity(1 << 18, file),
            Arc::new(schema),
            Arc::new(props.build()),
        )
        .map_err(&err)?;
        let n_params = param_columns.len();
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            kinds: columns.into_iter().map(|(_, k)| k).collect(),
            n_params,
            group_rows: group_rows.max(1),
            group: Group {
                numbers: vec![Vec::new(); n_params + MetricColumn::COUNT],
                ..Group::default()
            },
        })
    }

    /// Appends plant `plant`'s row: `number(c)` is numeric column `c` (the sampled
    /// parameters, then the metric columns, as in [`super::chunkfile`]); a diverged plant's
    /// metrics are not asked for (they are null); `design`: its tag and base row in a
    /// `saltelli` campaign. Plants must come in order.
    pub fn push(
        &mut self,
        plant: usize,
        design: Option<(String, usize)>,
        number: impl Fn(usize) -> f64,
        diverged: bool,
        t_diverged: Option<f64>,
        pass: Option<bool>,
    ) -> Result<(), CampaignError> {
        let g = &mut self.group;
        g.plant.push(plant as i64);
        if let Some((tag, base)) = design {
            g.design.push(ByteArray::from(tag.into_bytes()));
            g.base.push(base as i64);
        }
        for (c, col) in g.numbers.iter_mut().enumerate() {
            if c < self.n_params || !diverged {
                col.push(number(c));
            }
        }
        g.diverged.push(diverged);
        g.t_diverged.push(t_diverged);
        g.pass.push(pass);
        if (plant + 1).is_multiple_of(self.group_rows) {
            self.write_group()?;
        }
        Ok(())
    }

    /// Writes the last row group and the footer.
    pub fn finish(mut self) -> Result<(), CampaignError> {
        self.write_group()?;
        let err = parquet_err(&self.path);
        let mut out = self.writer.into_inner().map_err(&err)?;
        out.flush().map_err(io(&self.path))
    }

    /// Writes the rows held as one row group, column by column in the table's order.
    fn write_group(&mut self) -> Result<(), CampaignError> {
        let mut g = std::mem::take(&mut self.group);
        let numbers = std::mem::take(&mut g.numbers);
        let r = self.write_group_with(&g, &mut |c, out| {
            out.extend_from_slice(&numbers[c]);
            Ok(())
        });
        // The buffers' capacity is kept for the next group.
        g.plant.clear();
        g.design.clear();
        g.base.clear();
        g.numbers = numbers;
        g.numbers.iter_mut().for_each(Vec::clear);
        g.diverged.clear();
        g.t_diverged.clear();
        g.pass.clear();
        self.group = g;
        r
    }

    /// The end of the row group that plant `plant` starts or continues (exclusive; the
    /// file's last group may end before it).
    pub fn group_end(&self, plant: usize) -> usize {
        (plant / self.group_rows + 1) * self.group_rows
    }

    /// Writes plants `plants` (a whole row group: from a multiple of the group size, or the
    /// file's first plant, to [`group_end`](Self::group_end) or the file's last plant) as
    /// one row group, the same bytes as [`push`](Self::push) of each row: their
    /// `diverged`, `t_diverged` and `pass` cells, and `number(c, out)` appends
    /// numeric column `c`'s values (a metric's only for the plants that did not diverge),
    /// one column at a time, so that only one numeric column is held. Not mixed with
    /// [`push`](Self::push).
    pub fn write_columns(
        &mut self,
        plants: std::ops::Range<usize>,
        design: impl Fn(usize) -> Option<(String, usize)>,
        diverged: Vec<bool>,
        t_diverged: Vec<Option<f64>>,
        pass: Vec<Option<bool>>,
        number: &mut NumberColumn<'_>,
    ) -> Result<(), CampaignError> {
        debug_assert!(self.group.plant.is_empty(), "not mixed with push");
        let mut g = Group {
            diverged,
            t_diverged,
            pass,
            ..Group::default()
        };
        for plant in plants {
            g.plant.push(plant as i64);
            if let Some((tag, base)) = design(plant) {
                g.design.push(ByteArray::from(tag.into_bytes()));
                g.base.push(base as i64);
            }
        }
        self.write_group_with(&g, number)
    }

    /// Writes `g` (its numeric columns from `number`, see
    /// [`write_columns`](Self::write_columns)) as one row group, column by column in the
    /// table's order.
    fn write_group_with(
        &mut self,
        g: &Group,
        number: &mut NumberColumn<'_>,
    ) -> Result<(), CampaignError> {
        if g.plant.is_empty() {
            return Ok(());
        }
        let err = parquet_err(&self.path);
        let mut rg = self.writer.next_row_group().map_err(&err)?;
        let metric_defs: Vec<i16> = g.diverged.iter().map(|d| i16::from(!d)).collect();
        let mut values = Vec::with_capacity(g.plant.len());
        let mut c = 0;
        for kind in &self.kinds {
            if matches!(kind, ColumnKind::Parameter | ColumnKind::Metric) {
                values.clear();
                number(c, &mut values)?;
                c += 1;
            }
            let r = match kind {
                ColumnKind::Plant => column::<Int64Type, _>(&mut rg, &g.plant, None),
                ColumnKind::Design => column::<ByteArrayType, _>(&mut rg, &g.design, None),
                ColumnKind::Base => column::<Int64Type, _>(&mut rg, &g.base, None),
                ColumnKind::Parameter => column::<DoubleType, _>(&mut rg, &values, None),
                ColumnKind::Metric => column::<DoubleType, _>(&mut rg, &values, Some(&metric_defs)),
                ColumnKind::Diverged => column::<BoolType, _>(&mut rg, &g.diverged, None),
                ColumnKind::TDiverged => optional::<DoubleType, _>(&mut rg, &g.t_diverged),
                ColumnKind::Pass => optional::<BoolType, _>(&mut rg, &g.pass),
            };
            r.map_err(&err)?;
        }
        rg.close().map_err(&err)?;
        Ok(())
    }
}

/// The Parquet type of a column of this kind (see the module docs).
fn parquet_type(kind: ColumnKind) -> (Physical, Repetition) {
    match kind {
        ColumnKind::Plant | ColumnKind::Base => (Physical::INT64, Repetition::REQUIRED),
        ColumnKind::Design => (Physical::BYTE_ARRAY, Repetition::REQUIRED),
        ColumnKind::Parameter => (Physical::DOUBLE, Repetition::REQUIRED),
        ColumnKind::Metric | ColumnKind::TDiverged => (Physical::DOUBLE, Repetition::OPTIONAL),
        ColumnKind::Diverged => (Physical::BOOLEAN, Repetition::REQUIRED),
        ColumnKind::Pass => (Physical::BOOLEAN, Repetition::OPTIONAL),
    }
}

/// Writes the next column of `rg`: `values` (the non-null ones), `defs` (1 present, 0 null)
/// for an optional column.
fn column<T: DataType, W: Write + Send>(
    rg: &mut SerializedRowGroupWriter<'_, W>,
    values: &[T::T],
    defs: Option<&[i16]>,
) -> Result<(), ParquetError> {
    let mut col = rg
        .next_column()?
        .ok_or_else(|| ParquetError::General("the schema has fewer columns".into()))?;
    col.typed::<T>().write_batch(values, defs, None)?;
    col.close()
}

/// An optional column from its cells.
fn optional<T: DataType, W: Write + Send>(
    rg: &mut SerializedRowGroupWriter<'_, W>,
    cells: &[Option<T::T>],
) -> Result<(), ParquetError>
where
    T::T: Copy,
{
    let values: Vec<T::T> = cells.iter().flatten().copied().collect();
    let defs: Vec<i16> = cells.iter().map(|c| i16::from(c.is_some())).collect();
    column::<T, W>(rg, &values, Some(&defs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;

    /// Plant k's numeric column c, its divergence and pass (some of each kind, a NaN metric).
    fn number(k: usize, c: usize) -> f64 {
        if c == 3 && k == 13 {
            f64::NAN
        } else {
            (k as f64 + 0.1) / (c as f64 + 3.0)
        }
    }
    fn diverged(k: usize) -> bool {
        k.is_multiple_of(5)
    }
    fn pass(k: usize) -> Option<bool> {
        (!k.is_multiple_of(7)).then_some(k.is_multiple_of(3))
    }

    fn write(path: &Path, params: &[String], plants: std::ops::Range<usize>, group: usize) {
        let mut w = PlantsParquet::with_row_group(path, params, false, group).unwrap();
        for k in plants {
            let t = diverged(k).then_some(k as f64 * 1e-4);
            w.push(k, None, |c| number(k, c), diverged(k), t, pass(k))
                .unwrap();
        }
        w.finish().unwrap();
    }

    /// Row groups end at multiples of the group size of the global plant index; every cell
    /// reads back as written (bit for bit, nulls where the CSV is blank); the same rows
    /// give the same bytes.
    #[test]
    fn row_groups_at_global_plant_boundaries_and_cells_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let params = vec!["actual.mass_1".to_string(), "x".to_string()];
        let (a, b) = (dir.path().join("a.parquet"), dir.path().join("b.parquet"));
        write(&a, &params, 10..40, 8);
        write(&b, &params, 10..40, 8);
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());

        let r = SerializedFileReader::new(File::open(&a).unwrap()).unwrap();
        let groups: Vec<i64> = r
            .metadata()
            .row_groups()
            .iter()
            .map(|g| g.num_rows())
            .collect();
        assert_eq!(groups, [6, 8, 8, 8], "10..16, 16..24, 24..32, 32..40");
        let names: Vec<String> = table::columns(&params).into_iter().map(|c| c.0).collect();
        let mut k = 10;
        for row in r.get_row_iter(None).unwrap() {
            let row = row.unwrap();
            let cells: Vec<(&String, &Field)> = row.get_column_iter().collect();
            assert_eq!(cells.len(), names.len());
            for (i, (name, cell)) in cells.into_iter().enumerate() {
                assert_eq!(name, &names[i]);
                let want = match i {
                    0 => Field::Long(k as i64),
                    i if i <= params.len() => Field::Double(number(k, i - 1)),
                    i if i <= params.len() + MetricColumn::COUNT => {
                        if diverged(k) {
                            Field::Null
                        } else {
                            Field::Double(number(k, i - 1))
                        }
                    }
                    i if i == names.len() - 3 => Field::Bool(diverged(k)),
                    i if i == names.len() - 2 => match diverged(k) {
                        true => Field::Double(k as f64 * 1e-4),
                        false => Field::Null,
                    },
                    _ => pass(k).map_or(Field::Null, Field::Bool),
                };
                let same = match (cell, &want) {
                    (Field::Double(x), Field::Double(y)) => x.to_bits() == y.to_bits(),
                    (x, y) => x == y,
                };
                assert!(same, "plant {k}, {name}: {cell:?}, expected {want:?}");
            }
            k += 1;
        }
        assert_eq!(k, 40);
    }
}
