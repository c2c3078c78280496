//! File helpers shared by every writer of the project.

use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes a file atomically: the content goes to a temporary file in the same folder, which is
/// flushed, synced and then renamed over `path`. A crash or error leaves either the old file or
/// the complete new one, never a partial file. On Linux the temporary file has no name until it
/// is complete (`O_TMPFILE`), so a process killed mid-write leaves nothing behind either; where
/// the file system cannot do that, it is a hidden `.unigesture-*.tmp` file removed on error.
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
        return Err(std::io::Error::new(std::io::ErrorKind::IsADirectory, "the output path is a folder"));
    }
    #[cfg(target_os = "linux")]
    if let Some(file) = unnamed::create(dir)? {
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        let file = out.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        return unnamed::link_over(file, dir, path);
    }
    let tmp = temp_file_in(dir, ".unigesture-")?;
    let mut out = BufWriter::new(tmp);
    write(&mut out)?;
    let tmp = out.into_inner().map_err(|e| e.into_error())?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// An output file being written by another program: on Linux an unnamed file in the output's
/// folder (`O_TMPFILE`) that the program opens as `/dev/stdout` (it is the program's standard
/// output), so a kill at any moment leaves nothing behind; elsewhere a hidden named temporary
/// file beside the output.
pub struct ChildOutput {
    #[cfg(target_os = "linux")]
    unnamed: Option<std::fs::File>,
    named: Option<tempfile::NamedTempFile>,
    dir: std::path::PathBuf,
}

impl ChildOutput {
    /// A temporary output for `path`, in its folder.
    pub fn for_path(path: &Path) -> std::io::Result<ChildOutput> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => std::path::PathBuf::from("."),
        };
        if std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
            return Err(std::io::Error::new(std::io::ErrorKind::IsADirectory, "the output path is a folder"));
        }
        #[cfg(target_os = "linux")]
        if let Some(file) = unnamed::create(&dir)? {
            return Ok(ChildOutput { unnamed: Some(file), named: None, dir });
        }
        let named = temp_file_in(&dir, ".unigesture-")?;
        Ok(ChildOutput {
            #[cfg(target_os = "linux")]
            unnamed: None,
            named: Some(named),
            dir,
        })
    }

    /// The path to give the program as its output file, and what to give it as its standard
    /// output (the unnamed file, or nothing).
    pub fn target(&self) -> std::io::Result<(std::path::PathBuf, std::process::Stdio)> {
        #[cfg(target_os = "linux")]
        if let Some(file) = &self.unnamed {
            return Ok((std::path::PathBuf::from("/dev/stdout"), file.try_clone()?.into()));
        }
        let path = self.named.as_ref().map(|n| n.path().to_path_buf()).unwrap_or_default();
        Ok((path, std::process::Stdio::null()))
    }

    /// Syncs the finished file and renames it over `path`.
    pub fn persist(self, path: &Path) -> std::io::Result<()> {
        #[cfg(target_os = "linux")]
        if let Some(file) = self.unnamed {
            file.sync_all()?;
            return unnamed::link_over(file, &self.dir, path);
        }
        match self.named {
            Some(named) => {
                named.as_file().sync_all()?;
                named.persist(path).map(drop).map_err(|e| e.error)
            }
            None => Err(std::io::Error::other(format!("no output in {}", self.dir.display()))),
        }
    }
}

/// Unnamed temporary files (`O_TMPFILE`), given a name only once complete.
#[cfg(target_os = "linux")]
mod unnamed {
    use rustix::fs::{AtFlags, CWD, Mode, OFlags};
    use rustix::io::Errno;
    use std::fs::File;
    use std::path::Path;

    /// An unnamed file in `dir`, or `None` where the file system does not support them.
    pub fn create(dir: &Path) -> std::io::Result<Option<File>> {
        let flags = OFlags::TMPFILE | OFlags::RDWR | OFlags::CLOEXEC;
        match rustix::fs::open(dir, flags, Mode::from_raw_mode(0o644)) {
            Ok(fd) => Ok(Some(File::from(fd))),
            // Kernels or file systems without O_TMPFILE answer one of these.
            Err(Errno::OPNOTSUPP | Errno::ISDIR | Errno::INVAL) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// Gives the complete file its name through `/proc/self/fd`: `path` itself when nothing is
    /// there yet (one atomic link, so a kill leaves either no file or the complete one), else a
    /// hidden name in `dir` (a random one, chosen by `tempfile`) renamed over `path`; where
    /// `/proc` is not mounted, copies it into a named temporary file instead.
    pub fn link_over(mut file: File, dir: &Path, path: &Path) -> std::io::Result<()> {
        use std::os::fd::AsRawFd;
        let proc_path = format!("/proc/self/fd/{}", file.as_raw_fd());
        match rustix::fs::linkat(CWD, proc_path.as_str(), CWD, path, AtFlags::SYMLINK_FOLLOW) {
            Ok(()) => return Ok(()),
            Err(Errno::EXIST | Errno::NOENT | Errno::PERM | Errno::ACCESS) => {}
            Err(e) => return Err(e.into()),
        }
        let linked = tempfile::Builder::new().prefix(".unigesture-").suffix(".tmp").make_in(dir, |name| {
            rustix::fs::linkat(CWD, proc_path.as_str(), CWD, name, AtFlags::SYMLINK_FOLLOW).map_err(Into::into)
        });
        match linked {
            Ok(named) => return named.persist(path).map(drop).map_err(|e| e.error),
            Err(e) if matches!(Errno::from_io_error(&e), Some(Errno::NOENT | Errno::PERM | Errno::ACCESS)) => {}
            Err(e) => return Err(e),
        }
        use std::io::Seek;
        file.seek(std::io::SeekFrom::Start(0))?;
        let mut tmp = super::temp_file_in(dir, ".unigesture-")?;
        std::io::copy(&mut file, tmp.as_file_mut())?;
        tmp.as_file().sync_all()?;
        tmp.persist(path).map_err(|e| e.error)?;
        Ok(())
    }
}

/// A temporary file in `dir` for an atomic write, created with the permissions of an ordinary
/// new file (0644 before the umask) rather than the private 0600 of temporary files, so that the
/// file keeps them once renamed into place.
pub fn temp_file_in(dir: &Path, prefix: &str) -> std::io::Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    builder.prefix(prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    builder.tempfile_in(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_keeps_old_file_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_atomic(&path, |w| w.write_all(b"old")).unwrap();
        let err = write_atomic(&path, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("interrupted"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_folder_as_the_output_is_refused_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.bvh");
        std::fs::create_dir(&out).unwrap();
        let err = write_atomic(&out, |w| w.write_all(b"x")).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::IsADirectory);
        assert!(out.is_dir());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_temporary_file_has_no_name_while_it_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_atomic(&path, |w| {
            w.write_all(b"new")?;
            let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
            assert!(names.is_empty(), "{names:?}");
            Ok(())
        })
        .unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[cfg(unix)]
    #[test]
    fn written_files_are_readable_by_others() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bvh");
        write_atomic(&path, |w| w.write_all(b"x")).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o044, 0o044 & !umask(), "mode {mode:o}");
    }

    #[cfg(unix)]
    fn umask() -> u32 {
        // mkdir asks for 0777; what the new folder gets shows the umask.
        let dir = tempfile::tempdir().unwrap();
        let probe = dir.path().join("probe");
        std::fs::create_dir(&probe).unwrap();
        use std::os::unix::fs::PermissionsExt;
        0o777 & !std::fs::metadata(&probe).unwrap().permissions().mode()
    }
}
