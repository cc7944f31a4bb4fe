#!/usr/bin/env bash
# A private CA and a NATS server's TLS certificate for kinespec's shipped configurations
# (docs/nats/tls.conf; docs/nats.md, "TLS"), with the openssl command:
#   scripts/nats_tls.sh DIR HOST...    e.g. scripts/nats_tls.sh /etc/kinespec/nats 127.0.0.1 hall-a
# DIR/ca.pem (give it to the clients: --nats-tls-ca DIR/ca.pem), DIR/ca-key.pem (keep it away:
# it makes certificates), DIR/server-cert.pem and DIR/server-key.pem (the server's, for the
# names HOST... as IP addresses or DNS names), and DIR/client-cert.pem / client-key.pem, a client
# certificate of the same CA for servers that verify clients (`verify: true`). Keys are mode 600.
# Writes DIR/tls.conf too, the block a configuration of DIR includes (its paths whole).
# An existing CA in DIR is used again (new certificates, the same ca.pem for the clients).
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 DIR HOST..." >&2
  exit 2
fi
dir=$1
shift
mkdir -p "$dir"
cd "$dir"
umask 077
if [ ! -f ca.pem ] || [ ! -f ca-key.pem ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 3650 \
    -subj "/CN=kinespec NATS CA" -keyout ca-key.pem -out ca.pem 2>/dev/null
fi
san=""
for h in "$@"; do
  if [[ $h =~ ^[0-9.]+$ || $h == *:* ]]; then san+="IP:$h,"; else san+="DNS:$h,"; fi
done
san=${san%,}
make_cert() {  # NAME USAGE [SAN]
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj "/CN=kinespec $1" \
    -keyout "$1-key.pem" -out "$1.csr" 2>/dev/null
  local ext="extendedKeyUsage=$2"
  if [ -n "${3:-}" ]; then ext+=$'\n'"subjectAltName=$3"; fi
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 \
    -extfile <(printf '%s\n' "$ext") -out "$1-cert.pem" 2>/dev/null
  rm -f "$1.csr"
}
make_cert server serverAuth "$san"
make_cert client clientAuth
chmod 644 ca.pem server-cert.pem client-cert.pem
# the server reads certificate paths from where it runs, not from its configuration's folder:
# tls.conf names them whole
here=$(pwd -P)
umask 022
cat >tls.conf <<CONF
# Made by scripts/nats_tls.sh for $*: TLS on the clients' port (docs/nats.md, "TLS"), included by
# a configuration of this folder in place of its commented line. Clients: a tls:// URL and
# --nats-tls-ca $here/ca.pem. With verify: true every client would need a certificate of this
# CA as well (--nats-tls-cert / --nats-tls-key: client-cert.pem, client-key.pem).
tls {
  cert_file: "$here/server-cert.pem"
  key_file: "$here/server-key.pem"
  ca_file: "$here/ca.pem"
  timeout: 2
}
CONF
echo "nats_tls: $dir/ca.pem (for the clients), server-cert.pem and server-key.pem for $*, tls.conf" >&2
