//! `ttfs-gateway certs`: the certificates of one remote link, made in one command. Each side
//! (`plant/`, `controller/`) has its own CA (`ttfs link plant CA`, `ttfs link controller CA`),
//! which signs that side's certificate alone (common name `ttfs plant gateway` or `ttfs
//! controller gateway`): a certificate's issuer is its role. Each side's folder holds its key,
//! its certificate and, as `ca.pem`, the other side's CA, the only one its gateway trusts: the
//! plant's gateway takes no peer but one holding the controller's certificate, and a peer
//! showing the plant's own certificate is refused during the handshake. [`check_folder`]
//! refuses a folder of the wrong side, or of an earlier `certs` whose one CA signed both. The
//! CAs' keys are not kept, so no further certificate can be signed into the link (run the
//! command again for a new link, and copy each folder to its host).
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

/// The two sides' folders, and the roles their certificates carry.
pub const SIDES: [&str; 2] = ["plant", "controller"];

/// The files of one side's TLS identity in `dir`.
pub fn tls_files(dir: &Path) -> [PathBuf; 3] {
    [
        dir.join("ca.pem"),
        dir.join("cert.pem"),
        dir.join("key.pem"),
    ]
}

/// The side across the link from `side`.
fn other(side: &str) -> &'static str {
    if side == SIDES[0] {
        SIDES[1]
    } else {
        SIDES[0]
    }
}

/// The common name of the CA that signs `side`'s certificate.
pub fn ca_name(side: &str) -> String {
    format!("ttfs link {side} CA")
}

/// The common name of `side`'s certificate.
pub fn cert_name(side: &str) -> String {
    format!("ttfs {side} gateway")
}

/// The common name of the one CA of an earlier `certs`, which signed both sides.
const SHARED_CA_NAME: &str = "ttfs link CA";

/// The common name of the certificate in the PEM file `path`.
fn common_name(path: &Path) -> Result<String, GatewayError> {
    let bytes = msgs::file::read_bounded(path, 1 << 20)
        .map_err(|e| GatewayError::Usage(format!("--tls: {e}")))?;
    let bad = || {
        GatewayError::Usage(format!(
            "--tls: {} is not a PEM certificate (`ttfs-gateway certs` writes them)",
            path.display()
        ))
    };
    let (_, pem) = x509_parser::pem::parse_x509_pem(&bytes).map_err(|_| bad())?;
    let cert = pem.parse_x509().map_err(|_| bad())?;
    let cn = cert
        .subject()
        .iter_common_name()
        .next()
        .and_then(|c| c.as_str().ok())
        .unwrap_or_default()
        .to_string();
    Ok(cn)
}

/// Checks that the TLS folder `dir` is `side`'s (`plant` or `controller`): its certificate
/// names that role and its `ca.pem` is the other side's CA. Refuses the other side's folder
/// and a folder of an earlier `certs`, whose one CA signed both sides' certificates (a peer
/// holding either would be taken for the other side), saying what to do.
pub fn check_folder(dir: &Path, side: &str) -> Result<(), GatewayError> {
    let [ca, cert, _] = tls_files(dir);
    let d = dir.display();
    let again = "run `ttfs-gateway certs --out DIR --host NAME` again and copy each side's \
                 folder to its host";
    let ca_cn = common_name(&ca)?;
    if ca_cn == SHARED_CA_NAME {
        return Err(GatewayError::Usage(format!(
            "--tls {d} was made by an earlier `ttfs-gateway certs`, whose one CA signed both \
             sides' certificates, so a peer holding the {side}'s own certificate would be taken \
             for the {}: {again}",
            other(side)
        )));
    }
    let cert_cn = common_name(&cert)?;
    if cert_cn == cert_name(other(side)) {
        return Err(GatewayError::Usage(format!(
            "--tls {d} holds the {}'s certificate; the {side}'s gateway takes the {side}/ \
             folder of `ttfs-gateway certs`",
            other(side)
        )));
    }
    if cert_cn != cert_name(side) || ca_cn != ca_name(other(side)) {
        return Err(GatewayError::Usage(format!(
            "--tls {d}: its certificate is {cert_cn:?} and its ca.pem {ca_cn:?}, not the \
             {side}'s folder of `ttfs-gateway certs` ({:?} and {:?}): {again}",
            cert_name(side),
            ca_name(other(side))
        )));
    }
    Ok(())
}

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

/// A CA that signs `side`'s certificate.
fn make_ca(side: &str) -> Result<CertifiedIssuer<'static, KeyPair>, GatewayError> {
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(cert_err("a CA"))?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.distinguished_name
        .push(DnType::CommonName, ca_name(side));
    ca.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_key = KeyPair::generate().map_err(cert_err("a CA's key"))?;
    CertifiedIssuer::self_signed(ca, ca_key).map_err(cert_err("a CA"))
}

/// Writes both sides' CAs, keys and certificates under `args.out`; returns the folders.
pub fn write(args: &CertsArgs) -> Result<Vec<PathBuf>, GatewayError> {
    if !args.force {
        for side in SIDES {
            let files = tls_files(&args.out.join(side));
            if let Some(f) = files.iter().find(|f| f.exists()) {
                return Err(GatewayError::Usage(format!(
                    "{} exists: an earlier `certs` wrote there; give --force to replace it, or \
                     another --out",
                    f.display()
                )));
            }
        }
    }
    let cas = [make_ca(SIDES[0])?, make_ca(SIDES[1])?];
    let mut dirs = Vec::new();
    for (i, side) in SIDES.into_iter().enumerate() {
        let dir = args.out.join(side);
        std::fs::create_dir_all(&dir).map_err(|source| GatewayError::Io {
            path: dir.display().to_string(),
            source,
        })?;
        let mut p = CertificateParams::new(args.hosts.clone())
            .map_err(cert_err("a certificate for the names given"))?;
        p.distinguished_name
            .push(DnType::CommonName, cert_name(side));
        // Either side may listen or connect (`--listen`, `--connect`).
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        let key = KeyPair::generate().map_err(cert_err("a key"))?;
        let cert = p
            .signed_by(&key, &cas[i])
            .map_err(cert_err("a certificate"))?;
        let [ca_pem, cert_pem, key_pem] = tls_files(&dir);
        write_file(&ca_pem, &cas[1 - i].pem(), false)?;
        write_file(&cert_pem, &cert.pem(), false)?;
        write_file(&key_pem, &key.serialize_pem(), true)?;
        dirs.push(dir);
    }
    Ok(dirs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn certs(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ttfs-certs-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        write(&CertsArgs {
            out: d.clone(),
            hosts: vec!["127.0.0.1".into(), "plant-host".into()],
            force: false,
        })
        .unwrap();
        d
    }

    #[test]
    fn each_side_has_its_role_and_trusts_only_the_others_ca() {
        let d = certs("roles");
        for side in SIDES {
            let [ca, cert, _] = tls_files(&d.join(side));
            assert_eq!(common_name(&cert).unwrap(), cert_name(side));
            assert_eq!(common_name(&ca).unwrap(), ca_name(other(side)));
            check_folder(&d.join(side), side).unwrap();
        }
        let e = check_folder(&d.join("plant"), "controller")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("holds the plant's certificate") && e.contains("controller/ folder"),
            "{e}"
        );
        let e = write(&CertsArgs {
            out: d.clone(),
            hosts: vec!["x".into()],
            force: false,
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("give --force"), "{e}");
    }

    #[test]
    fn a_folder_whose_one_ca_signed_both_sides_is_refused() {
        let d = certs("shared");
        // An earlier `certs`: one CA, named so, beside the certificate.
        let mut ca = CertificateParams::new(Vec::<String>::new()).unwrap();
        ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        ca.distinguished_name
            .push(DnType::CommonName, SHARED_CA_NAME);
        let ca = CertifiedIssuer::self_signed(ca, KeyPair::generate().unwrap()).unwrap();
        std::fs::write(d.join("plant").join("ca.pem"), ca.pem()).unwrap();
        let e = check_folder(&d.join("plant"), "plant")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("one CA signed both") && e.contains("run `ttfs-gateway certs"),
            "{e}"
        );
    }
}
