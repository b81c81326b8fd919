# fenics_fibershell on Debian 12: the same install script as the README.
#   docker build -t fibershell .
#   docker run --rm -v "$PWD/results:/opt/fenics_fibershell/results" fibershell
FROM debian:12
WORKDIR /opt/fenics_fibershell
COPY . .
RUN bash scripts/install.sh
CMD ["make", "demo"]
