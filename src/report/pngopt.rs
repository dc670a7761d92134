//! Smaller PNGs: plotters' bitmap encoder compresses for speed (a 1100×1100 scatter-plot
//! matrix takes 880 KB); [`recompress`] re-encodes a file losslessly at the best zlib level
//! with adaptive row filters (200 KB for the same pixels), which keeps a report with many
//! embedded figures small.

use std::fs::File;
use std::io::{self, BufWriter};
use std::path::Path;

fn other<E: std::fmt::Display>(path: &Path) -> impl FnOnce(E) -> io::Error + '_ {
    move |e| io::Error::other(format!("{}: {e}", path.display()))
}

/// Re-encodes the PNG at `path` in place, pixel for pixel.
pub fn recompress(path: &Path) -> io::Result<()> {
    let mut reader = png::Decoder::new(File::open(path)?)
        .read_info()
        .map_err(other(path))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(other(path))?;
    buf.truncate(info.buffer_size());
    let mut enc = png::Encoder::new(BufWriter::new(File::create(path)?), info.width, info.height);
    enc.set_color(info.color_type);
    enc.set_depth(info.bit_depth);
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut w = enc.write_header().map_err(other(path))?;
    w.write_image_data(&buf).map_err(other(path))?;
    w.finish().map_err(other(path))
}
