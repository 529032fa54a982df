//! Presets: TOML files validated into a typed [`Plan`].
//!
//! Every problem found in a file is reported, each with the file, the line, the dotted key and,
//! for a misspelt key, the nearest valid one. This module builds no solver state.
//!
//! Layer: above the physics (it names their parameter types) and `units`, below `scene`.
//! Parts: `source` (texts, overrides, issues), `plan` (the typed plan), `validate` (the
//! validator), `schema` (the keys and their kinds), `run` (the `[run]` table), `sweep` (the
//! `[sweep]` table).

mod plan;
mod run;
pub mod schema;
mod source;
mod sweep;
mod validate;

pub use plan::*;
pub use source::*;
pub use sweep::*;
use validate::*;

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::units::{Dim, Quantity, Scale};
use schema::{Kind, EXACTLY_ONE_OF};
