# gsh-dolfinx on Debian 12 with FEniCSx/dolfinx 0.5.2 from Debian's packages.
#   docker build -f docker/Dockerfile -t gsh-dolfinx .
#   docker run --rm gsh-dolfinx                     # make demo
#   docker run --rm -v $PWD/results:/opt/gsh-dolfinx/results gsh-dolfinx make demo
FROM debian:bookworm

ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends git make ca-certificates \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/gsh-dolfinx
COPY . /opt/gsh-dolfinx

# The same script `make setup` runs: Debian packages, then .venv with the
# package installed in editable mode.
RUN bash scripts/setup.sh \
 && apt-get clean && rm -rf /var/lib/apt/lists/*

# mpirun runs as root in the container; CMA single-copy needs ptrace, which
# containers usually lack, so OpenMPI's shared-memory transport must not use it.
ENV OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_btl_vader_single_copy_mechanism=none \
    OMP_NUM_THREADS=1

CMD ["make", "demo"]
