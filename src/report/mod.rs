//! Outputs: CSV and JSON files, figures, the campaign report page.

pub mod axis;
pub mod figures;
pub mod font;
pub mod histplot;
pub mod html;
pub mod number;
pub mod output;
pub mod pngopt;
pub mod search;
pub mod summary;
pub mod trajectory;
pub mod uq;
pub mod uqplot;
