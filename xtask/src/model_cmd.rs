use crate::CmdError;
#[derive(clap::Args)]
pub struct Args {}
pub fn run(_a: Args) -> Result<(), CmdError> {
    Err(CmdError::failed("`xtask model` is not implemented yet"))
}
