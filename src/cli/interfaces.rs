//! `map_scorer interfaces`: what the tool puts on the wire and into bags.

use crate::msgs::{self, cdr::CdrError, RosMessage, TypeVisitor};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Every message type: ROS name, DDS type name, field count.
    List,
    /// The full ros2msg schema of a type, as written into bags.
    Show {
        /// ROS type name, e.g. map_scorer_msgs/msg/ScoredMap.
        type_name: String,
    },
    /// Decode a CDR payload (encapsulation header included) and print it.
    Decode {
        /// ROS type name, e.g. geometry_msgs/msg/PoseStamped.
        type_name: String,
        /// File holding the payload; `-` reads standard input.
        file: PathBuf,
        /// The file holds hexadecimal text instead of raw bytes.
        #[arg(long)]
        hex: bool,
    },
    /// Encode and decode a default value of every type, checking the round trip.
    Check,
}

pub fn run(args: Args) -> Result<ExitCode> {
    match args.action {
        Action::List => {
            struct List;
            impl TypeVisitor for List {
                fn visit<T: RosMessage>(&mut self) {
                    println!(
                        "{:<48} {:<56} {} fields",
                        T::ROS_NAME,
                        T::DDS_TYPE_NAME,
                        T::FIELDS.len()
                    );
                }
            }
            msgs::visit_all_types(&mut List);
            Ok(ExitCode::SUCCESS)
        }
        Action::Show { type_name } => {
            let schema = with_type(&type_name, |op| op.schema)?;
            print!("{schema}");
            if !schema.ends_with('\n') {
                println!();
            }
            Ok(ExitCode::SUCCESS)
        }
        Action::Decode {
            type_name,
            file,
            hex,
        } => {
            let raw = if file.as_os_str() == "-" {
                let mut buf = Vec::new();
                std::io::Read::read_to_end(&mut std::io::stdin(), &mut buf)?;
                buf
            } else {
                std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?
            };
            let payload = if hex { parse_hex(&raw)? } else { raw };
            let decode = with_type(&type_name, |op| op.decode_debug)?;
            match decode(&payload) {
                Ok(text) => {
                    println!("{text}");
                    Ok(ExitCode::SUCCESS)
                }
                Err(e) => bail!("{} bytes do not decode as {type_name}: {e}", payload.len()),
            }
        }
        Action::Check => {
            struct Check(Vec<String>, usize);
            impl TypeVisitor for Check {
                fn visit<T: RosMessage>(&mut self) {
                    self.1 += 1;
                    let value = T::default();
                    let bytes = value.to_cdr();
                    match T::from_cdr(&bytes) {
                        Ok(back) if back == value => {
                            println!("ok   {:<48} {:>4} bytes", T::ROS_NAME, bytes.len())
                        }
                        Ok(_) => self
                            .0
                            .push(format!("{}: round trip changed value", T::ROS_NAME)),
                        Err(e) => self.0.push(format!("{}: {e}", T::ROS_NAME)),
                    }
                }
            }
            let mut check = Check(Vec::new(), 0);
            msgs::visit_all_types(&mut check);
            for failure in &check.0 {
                println!("FAIL {failure}");
            }
            println!(
                "{} types: {} passed, {} failed",
                check.1,
                check.1 - check.0.len(),
                check.0.len()
            );
            Ok(if check.0.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
    }
}

/// Operations on one type chosen by name at run time.
struct TypeOps {
    schema: &'static str,
    decode_debug: fn(&[u8]) -> Result<String, CdrError>,
}

fn with_type<R>(name: &str, f: impl FnOnce(&TypeOps) -> R) -> Result<R> {
    struct Find<'a> {
        name: &'a str,
        found: Option<TypeOps>,
    }
    impl TypeVisitor for Find<'_> {
        fn visit<T: RosMessage>(&mut self) {
            // Accept pkg/msg/Type and the short pkg/Type form.
            if T::ROS_NAME == self.name || T::ROS_NAME.replacen("/msg/", "/", 1) == self.name {
                self.found = Some(TypeOps {
                    schema: T::SCHEMA,
                    decode_debug: |bytes| T::from_cdr(bytes).map(|v| format!("{v:#?}")),
                });
            }
        }
    }
    let mut find = Find { name, found: None };
    msgs::visit_all_types(&mut find);
    match find.found {
        Some(ops) => Ok(f(&ops)),
        None => bail!("unknown message type '{name}' (see `map_scorer interfaces list`)"),
    }
}

fn parse_hex(text: &[u8]) -> Result<Vec<u8>> {
    let digits: Vec<u8> = text
        .iter()
        .copied()
        .filter(|c| !c.is_ascii_whitespace())
        .collect();
    if !digits.len().is_multiple_of(2) {
        bail!("odd number of hex digits");
    }
    digits
        .chunks(2)
        .map(|pair| {
            let s = std::str::from_utf8(pair).context("not hex")?;
            u8::from_str_radix(s, 16).with_context(|| format!("'{s}' is not a hex byte"))
        })
        .collect()
}
