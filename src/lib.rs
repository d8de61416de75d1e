//! masked-irl: scenario files, dataset commands and the `mirl` command-line interface.
