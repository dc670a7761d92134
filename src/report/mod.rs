//! Outputs: CSV and JSON files, figures, the campaign report page.

pub mod font;
pub mod histplot;
pub mod html;
