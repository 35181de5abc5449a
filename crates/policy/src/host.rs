//! The machine a policy was trained or evaluated on. Same seed ⇒ same bits holds per machine
//! only: libtorch's CPU kernels (chosen by instruction set, thread count and batch size) round
//! differently on another CPU, and a retrained seed there is another sample of the experiment
//! (BENCHMARKS.md measured 0.06–0.30 success swings per arm). So results say where they ran.

use serde::{Deserialize, Serialize};

/// The CPU features that change which kernels libtorch (oneDNN, its GEMMs) runs.
const KERNEL_FEATURES: [&str; 8] = [
    "avx2",
    "fma",
    "avx512f",
    "avx512_vnni",
    "avx512_bf16",
    "amx_tile",
    "amx_bf16",
    "sve",
];

/// Where a stage ran: CPU model, the kernel-relevant instruction sets, libtorch's intra-op
/// threads and version.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Host {
    /// `model name` from /proc/cpuinfo (`unknown` where there is none).
    pub cpu: String,
    /// Those of [`KERNEL_FEATURES`] the CPU reports, in that order.
    pub features: Vec<String>,
    /// libtorch's intra-op threads when recorded.
    pub threads: i32,
    /// The libtorch the binary links (its `torch/version.py`, read at build time).
    pub libtorch: String,
}

impl Host {
    /// This machine, now.
    pub fn current() -> Self {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        Self::from_cpuinfo(&info, crate::threads())
    }

    /// Parses /proc/cpuinfo's first processor (x86 `model name` / `flags`, Arm `Features`).
    fn from_cpuinfo(info: &str, threads: i32) -> Self {
        let field = |keys: &[&str]| {
            info.lines().find_map(|l| {
                let (k, v) = l.split_once(':')?;
                keys.contains(&k.trim()).then(|| v.trim().to_string())
            })
        };
        let cpu = field(&["model name", "Model name"]).unwrap_or_else(|| "unknown".into());
        let flags = field(&["flags", "Features"]).unwrap_or_default();
        let have: Vec<&str> = flags.split_whitespace().collect();
        let features = KERNEL_FEATURES
            .iter()
            .filter(|f| have.contains(f))
            .map(|f| f.to_string())
            .collect();
        Host {
            cpu,
            features,
            threads,
            libtorch: env!("DEMOSPEEDUP_LIBTORCH").to_string(),
        }
    }

    /// One line for logs and tables: `AMD EPYC (avx2 fma avx512f), 2 threads, libtorch 2.13.0`.
    pub fn summary(&self) -> String {
        format!(
            "{} ({}), {} thread{}, libtorch {}",
            self.cpu,
            self.features.join(" "),
            self.threads,
            if self.threads == 1 { "" } else { "s" },
            self.libtorch
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_first_processor_and_keeps_kernel_flags_in_order() {
        let info = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 9B14\n\
                    flags\t\t: fpu sse2 avx512f fma avx2 avx512_bf16 ht\n\n\
                    processor\t: 1\nmodel name\t: other\nflags\t\t: amx_tile\n";
        let h = Host::from_cpuinfo(info, 2);
        assert_eq!(h.cpu, "AMD EPYC 9B14");
        assert_eq!(h.features, ["avx2", "fma", "avx512f", "avx512_bf16"]);
        assert_eq!(h.threads, 2);
        assert!(h.libtorch.starts_with("2.13.0"), "{}", h.libtorch);
        assert_eq!(
            h.summary(),
            format!(
                "AMD EPYC 9B14 (avx2 fma avx512f avx512_bf16), 2 threads, libtorch {}",
                h.libtorch
            )
        );
    }

    #[test]
    fn without_cpuinfo_the_cpu_is_unknown() {
        let h = Host::from_cpuinfo("", 1);
        assert_eq!((h.cpu.as_str(), h.features.len()), ("unknown", 0));
        assert!(h.summary().starts_with("unknown (), 1 thread,"));
    }
}
