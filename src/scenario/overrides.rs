//! `--set key=value` overrides, applied to the TOML tree before validation, so an override
//! is checked exactly like a value written in the file.

use super::error::ScenarioError;
use toml::Value;

/// Parses `key=value`. The value is read as a TOML value (`1e-4`, `[1, 2, 3]`, `"lhs"`);
/// anything that is not valid TOML is taken as a bare string.
pub fn parse_set(arg: &str) -> Result<(String, Value), ScenarioError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| ScenarioError::new(arg, "--set expects key=value"))?;
    let key = key.trim();
    split_path(key).map_err(|r| ScenarioError::new(arg, r))?;
    let raw = raw.trim();
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("parsed key"),
        Err(_) => Value::String(raw.to_string()),
    };
    Ok((key.to_string(), value))
}

/// Splits a dotted key path into segments, TOML style: a segment in double quotes may hold
/// dots (`uncertainty."actual.mass".low` → `uncertainty`, `actual.mass`, `low`).
pub fn split_path(path: &str) -> Result<Vec<String>, String> {
    let mut segs = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut was_quoted = false;
    for c in path.chars() {
        match c {
            '"' => {
                quoted = !quoted;
                was_quoted = true;
            }
            '.' if !quoted => {
                if cur.is_empty() && !was_quoted {
                    return Err(format!("`{path}`: empty segment in the key path"));
                }
                segs.push(std::mem::take(&mut cur));
                was_quoted = false;
            }
            c => cur.push(c),
        }
    }
    if quoted {
        return Err(format!("`{path}`: unterminated quote in the key path"));
    }
    if cur.is_empty() && !was_quoted {
        return Err(format!("`{path}`: needs a dotted key path"));
    }
    segs.push(cur);
    Ok(segs)
}

/// Sets `path` (dotted; numeric segments index arrays, e.g. `disturbance.0.bias`; quoted
/// segments may hold dots) in `root`, creating tables on the way. The result is validated by
/// the loader like the file itself.
pub fn apply(root: &mut toml::Table, path: &str, value: Value) -> Result<(), ScenarioError> {
    let owned = split_path(path).map_err(|r| ScenarioError::new(path, r))?;
    let segs: Vec<&str> = owned.iter().map(String::as_str).collect();
    let mut cur: &mut Value = root
        .entry(segs[0].to_string())
        .or_insert_with(|| Value::Table(Default::default()));
    if segs.len() == 1 {
        *cur = value;
        return Ok(());
    }
    for (depth, seg) in segs.iter().enumerate().skip(1) {
        let last = depth == segs.len() - 1;
        let here = segs[..depth].join(".");
        cur = match cur {
            Value::Table(t) => {
                if last {
                    t.insert(seg.to_string(), value);
                    return Ok(());
                }
                t.entry(seg.to_string())
                    .or_insert_with(|| Value::Table(Default::default()))
            }
            Value::Array(a) => {
                let idx: usize = seg.parse().map_err(|_| {
                    ScenarioError::new(path, format!("`{here}` is an array: expected an index"))
                })?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or_else(|| {
                    ScenarioError::new(
                        path,
                        format!("index {idx} out of range (`{here}` has {len})"),
                    )
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(ScenarioError::new(
                    path,
                    format!("`{here}` is a value, not a table"),
                ))
            }
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_parses_numbers_arrays_and_bare_strings() {
        assert_eq!(parse_set("a.b=2").unwrap().1, Value::Integer(2));
        assert_eq!(parse_set("a.b = 1e-4").unwrap().1, Value::Float(1e-4));
        assert_eq!(
            parse_set("sampling.method=lhs").unwrap().1,
            Value::String("lhs".into())
        );
        assert!(matches!(
            parse_set("a.b=[1,2,3]").unwrap().1,
            Value::Array(_)
        ));
        assert!(parse_set("novalue").is_err());
    }

    #[test]
    fn apply_creates_tables_and_indexes_arrays() {
        let mut t: toml::Table = "[[disturbance]]\nt_on = 1.0\n".parse().unwrap();
        apply(&mut t, "simulation.dt", Value::Float(1e-4)).unwrap();
        apply(&mut t, "disturbance.0.t_on", Value::Float(2.0)).unwrap();
        assert_eq!(t["simulation"]["dt"], Value::Float(1e-4));
        assert_eq!(t["disturbance"][0]["t_on"], Value::Float(2.0));
        assert!(apply(&mut t, "disturbance.3.t_on", Value::Float(2.0)).is_err());
        apply(&mut t, "uncertainty.\"actual.mass\".rel", Value::Float(0.2)).unwrap();
        assert_eq!(t["uncertainty"]["actual.mass"]["rel"], Value::Float(0.2));
        assert!(split_path("a..b").is_err());
        assert!(split_path("a.\"b").is_err());
    }
}
