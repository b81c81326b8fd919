# fenics_fibershell on Debian 12: the same install script as the README.
# The README's "Docker" section has the build and run lines (make container-test runs them).
FROM debian:12
WORKDIR /opt/fenics_fibershell
# The Debian packages first, from the two files that name them: the engine keeps
# this layer (5 min to build) until the package list changes.  apt's downloaded
# packages and lists are 0.6 GB the image does not need.
COPY scripts/install.sh scripts/debian-packages.sh scripts/
RUN bash scripts/install.sh --packages && apt-get clean && rm -rf /var/lib/apt/lists/*
COPY . .
RUN bash scripts/install.sh
# Compile the demo's and the benchmarks' forms into the image's JIT cache, so
# that container runs of them do not compile (FFCx + gcc: minutes cold).
RUN make jit-cache
CMD ["make", "demo"]
