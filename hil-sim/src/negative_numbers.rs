//! clap's parser, told that an option's value may start with `-`: both
//! binaries (`hil-sim`, `servod`) pass every command through
//! [`allow_negative_numbers`] so that `--hz -5` reaches the option's own
//! parser, which names the allowed range, instead of clap's "unexpected
//! argument '-5' found".

/// `command` and all its subcommands with `allow_negative_numbers` on
/// every option that takes a value (and any value on list options).
pub fn allow_negative_numbers(command: clap::Command) -> clap::Command {
    let command = command.mut_args(|arg| {
        if arg.get_value_delimiter().is_some() {
            // A list such as `-1,2` is no number to clap: take any value.
            arg.allow_hyphen_values(true)
        } else if arg.get_action().takes_values() {
            arg.allow_negative_numbers(true)
        } else {
            arg
        }
    });
    let names: Vec<String> = command
        .get_subcommands()
        .map(|s| s.get_name().to_owned())
        .collect();
    names.into_iter().fold(command, |command, name| {
        command.mut_subcommand(name, allow_negative_numbers)
    })
}
