# The local Python base (deploy/podman/base-image builds it on the debootstrapped Debian): a venv
# first on PATH, since Debian's pip refuses to install into the system Python, and the host's
# extra CA certificates, so that pip reaches the package index through a TLS-intercepting
# gateway. It stands in for python:3.11-slim where no registry can be reached.
ARG DEBIAN
FROM ${DEBIAN}
COPY ca-certificates/ /usr/local/share/ca-certificates/
RUN update-ca-certificates --fresh >/dev/null && python3 -m venv /opt/venv
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 PIP_CERT=/etc/ssl/certs/ca-certificates.crt
CMD ["python"]
