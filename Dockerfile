# fenics_fibershell on Debian 12: the same install script as the README.
# The README's "Docker" section has the build and run lines (make container-test runs them).
FROM debian:12
WORKDIR /opt/fenics_fibershell
COPY . .
# apt's downloaded packages and lists are 0.6 GB the image does not need
RUN bash scripts/install.sh && apt-get clean && rm -rf /var/lib/apt/lists/*
# Compile the demo's and the benchmarks' forms into the image's JIT cache, so
# that container runs of them do not compile (FFCx + gcc: minutes cold).
RUN make jit-cache
CMD ["make", "demo"]
