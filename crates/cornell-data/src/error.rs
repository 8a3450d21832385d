use std::fmt;
use std::path::{Path, PathBuf};

/// What is wrong with one line of a rectangle file.
#[derive(Debug, Clone, PartialEq)]
pub enum RectLineProblem {
    /// The line does not hold exactly two numbers `x y`.
    TokenCount {
        /// How many whitespace-separated tokens were found.
        found: usize,
    },
    /// A token is not a decimal number.
    NotANumber {
        /// The token as written.
        token: String,
    },
    /// A token is infinite (NaN is handled by dropping the rectangle, not here).
    Infinite {
        /// The token as written.
        token: String,
    },
    /// The file ends in the middle of a rectangle: the number of point lines is not a
    /// multiple of 4. The line is the first line of the incomplete rectangle.
    IncompleteRectangle {
        /// How many point lines the file has in total.
        point_lines: usize,
    },
    /// The four points have no opening direction (p0→p1 and p3→p2 average to zero length).
    Degenerate,
}

impl fmt::Display for RectLineProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RectLineProblem::TokenCount { found } => {
                write!(f, "expected two numbers `x y`, found {found} token(s)")
            }
            RectLineProblem::NotANumber { token } => write!(f, "`{token}` is not a number"),
            RectLineProblem::Infinite { token } => write!(f, "`{token}` is infinite"),
            RectLineProblem::IncompleteRectangle { point_lines } => write!(
                f,
                "incomplete rectangle: the file has {point_lines} point lines, not a multiple of 4 \
                 (each rectangle is 4 lines `x y`)"
            ),
            RectLineProblem::Degenerate => {
                write!(
                    f,
                    "the rectangle starting here has a zero-length opening edge p0→p1"
                )
            }
        }
    }
}

/// Every way reading a dataset can fail. Each variant names the file (and the line where
/// there is one), so a message alone tells the user what to fix.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A malformed line in a `cpos`/`cneg` rectangle file.
    #[error("{}:{line}: {problem}", path.display())]
    RectFile {
        /// The rectangle file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        problem: RectLineProblem,
    },
    /// A malformed line in a Jacquard `N_ID_grasps.txt` file.
    #[error("{}:{line}: {problem}", path.display())]
    GraspFile {
        /// The grasp file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        problem: crate::jacquard::GraspLineProblem,
    },
    /// A Jacquard grasp file without a grasp line.
    #[error("{}: no grasps (expected lines `x;y;theta;opening;jaw size`)", path.display())]
    EmptyGraspFile {
        /// The grasp file.
        path: PathBuf,
    },
    /// A rectangle file with no rectangle lines at all.
    #[error("{}: empty rectangle file (expected 4 lines `x y` per rectangle)", path.display())]
    EmptyRectFile {
        /// The rectangle file.
        path: PathBuf,
    },
    /// A rectangle file exists but the image it labels does not.
    #[error("{}: missing image for labels {}", expected.display(), labels.display())]
    MissingImage {
        /// The label file that was found.
        labels: PathBuf,
        /// Where the image was expected.
        expected: PathBuf,
    },
    /// An image exists but one of its label files does not.
    #[error("{}: missing label file for image {}", expected.display(), image.display())]
    MissingLabels {
        /// The image that was found.
        image: PathBuf,
        /// Where the label file was expected.
        expected: PathBuf,
    },
    /// An image file could not be decoded.
    #[error("{}: cannot decode image: {message}", path.display())]
    ImageDecode {
        /// The image.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// An image is smaller than the centre crop the pipeline takes from it.
    #[error("{}: image is {width}x{height}, smaller than the {min}x{min} centre crop", path.display())]
    ImageTooSmall {
        /// The image.
        path: PathBuf,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// The crop size it must hold.
        min: u32,
    },
    /// The dataset directory does not look like a dataset of the format asked for (or of any).
    #[error("{}: {message}", dir.display())]
    Layout {
        /// The directory given.
        dir: PathBuf,
        /// What was expected and what was found.
        message: String,
    },
    /// A malformed line in `z.txt`.
    #[error("{}:{line}: {message}", path.display())]
    ZFile {
        /// The z.txt file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A malformed line (or element) of a label file, for formats without a variant of
    /// their own.
    #[error("{}:{line}: {message}", path.display())]
    LabelLine {
        /// The label file.
        path: PathBuf,
        /// 1-based line number (or element number).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A malformed element of a structured label file (a JSON shape, say), named by its
    /// place in the file.
    #[error("{}: {element}: {message}", path.display())]
    LabelElement {
        /// The label file.
        path: PathBuf,
        /// Where in it: `shapes[2]`.
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A malformed camera file, naming the key.
    #[error("{}: {key}: {message}", path.display())]
    Camera {
        /// The camera file.
        path: PathBuf,
        /// The key (`camera_matrix.data[2]`).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A fold number or split setting outside what is defined.
    #[error("{0}")]
    Split(String),
    /// An unknown `data.input`, or a depth input without its depth image.
    #[error("{0}")]
    Input(String),
    /// A depth image that is not a single-channel float32 TIFF.
    #[error("{}: {message}", path.display())]
    Depth {
        /// The TIFF file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An augmentation setting that cannot be applied (e.g. a crop larger than the image).
    #[error("augmentation: {0}")]
    Transform(String),
    /// An image id that is not in the dataset.
    #[error("no image `{id}` in dataset {}", dir.display())]
    UnknownImage {
        /// The id asked for.
        id: String,
        /// The dataset directory.
        dir: PathBuf,
    },
}

impl DataError {
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DataError + '_ {
        move |source| DataError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Result with [`DataError`].
pub type Result<T, E = DataError> = std::result::Result<T, E>;
