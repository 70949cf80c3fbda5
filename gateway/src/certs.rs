//! `ttfs-gateway certs`: the certificates of one remote link, made in one command: a CA of
//! the link, and for each side (`plant/`, `controller/`) a key and a certificate signed by it,
//! with the CA's certificate beside them. Each side's folder is what its gateway's `--tls`
//! takes; the CA's key is not kept, so no further certificate can be signed into the link
//! (run the command again for a new link, and copy each folder to its host).
use std::io::Write as _;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, CertifiedIssuer, DnType, ExtendedKeyUsagePurpose, IsCa,
    KeyPair, KeyUsagePurpose,
};

use crate::GatewayError;

/// `ttfs-gateway certs`.
#[derive(Debug, Clone, clap::Args)]
pub struct CertsArgs {
    /// Folder to write `plant/` and `controller/` into (each ca.pem, cert.pem, key.pem).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// A name or IP address the connecting side reaches the listening side by (repeatable;
    /// it is checked during the handshake). Both certificates carry every name given.
    #[arg(long = "host", value_name = "NAME", required = true)]
    pub hosts: Vec<String>,
    /// Replace the files of an earlier `certs` in --out.
    #[arg(long)]
    pub force: bool,
}

/// The two sides' folders.
pub const SIDES: [&str; 2] = ["plant", "controller"];

fn cert_err(what: &str) -> impl FnOnce(rcgen::Error) -> GatewayError + '_ {
    move |e| GatewayError::Usage(format!("could not make {what}: {e}"))
}

fn write_file(p: &Path, text: &str, private: bool) -> Result<(), GatewayError> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let io = |source| GatewayError::Io {
        path: p.display().to_string(),
        source,
    };
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(if private { 0o600 } else { 0o644 })
        .custom_flags(libc_o_nofollow())
        .open(p)
        .map_err(io)?;
    f.write_all(text.as_bytes()).map_err(io)
}

/// O_NOFOLLOW: a key is never written through a link.
fn libc_o_nofollow() -> i32 {
    0o400000
}

/// Writes the CA and both sides' keys and certificates under `args.out`; returns the folders.
pub fn write(args: &CertsArgs) -> Result<Vec<PathBuf>, GatewayError> {
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(cert_err("the CA"))?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name
        .push(DnType::CommonName, "ttfs link CA");
    ca.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_key = KeyPair::generate().map_err(cert_err("the CA's key"))?;
    let ca = CertifiedIssuer::self_signed(ca, ca_key).map_err(cert_err("the CA"))?;
    let mut dirs = Vec::new();
    for side in SIDES {
        let dir = args.out.join(side);
        let files = crate::link::tls_files(&dir);
        if !args.force {
            if let Some(f) = files.iter().find(|f| f.exists()) {
                return Err(GatewayError::Usage(format!(
                    "{} exists: an earlier `certs` wrote there; give --force to replace it, or \
                     another --out",
                    f.display()
                )));
            }
        }
        std::fs::create_dir_all(&dir).map_err(|source| GatewayError::Io {
            path: dir.display().to_string(),
            source,
        })?;
        let mut p = CertificateParams::new(args.hosts.clone())
            .map_err(cert_err("a certificate for the names given"))?;
        p.distinguished_name
            .push(DnType::CommonName, format!("ttfs {side} gateway"));
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        let key = KeyPair::generate().map_err(cert_err("a key"))?;
        let cert = p.signed_by(&key, &ca).map_err(cert_err("a certificate"))?;
        let [ca_pem, cert_pem, key_pem] = files;
        write_file(&ca_pem, &ca.pem(), false)?;
        write_file(&cert_pem, &cert.pem(), false)?;
        write_file(&key_pem, &key.serialize_pem(), true)?;
        dirs.push(dir);
    }
    Ok(dirs)
}
