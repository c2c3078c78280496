//! Why a network could not be built.

/// Why a network could not be built from its configuration.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration whose values do not make a network.
    #[error("{0}")]
    Config(String),
    /// A skeleton the network cannot be built for.
    #[error("skeleton '{name}': {message}")]
    Skeleton {
        /// The skeleton's name.
        name: String,
        /// What does not fit.
        message: String,
    },
    /// A checkpoint file that cannot be read or does not fit the network (one line per file:
    /// the key and the expected shape where one is to blame).
    #[error("{file}: {message}")]
    Checkpoint {
        /// The file.
        file: String,
        /// What is wrong with it.
        message: String,
    },
}
