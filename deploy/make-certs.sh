#!/usr/bin/env bash
# The cell's PKI for mutual TLS: a CA (made once, kept), a router certificate naming every DNS name and
# IP address agents use to reach it, and one certificate per role whose common name is the role
# (camera, reasoner, arm, operator, recorder, viewer): deploy/acl.json5 grants each role its rights by it.
#
# Usage: deploy/make-certs.sh OUT_DIR ROUTER_NAME_OR_IP [MORE_NAMES_OR_IPS...]
#   e.g. deploy/make-certs.sh /etc/oracle-grasp/pki router.lab 192.168.1.10
# Besides the PEM files it writes the Zenoh configs that use them: OUT_DIR/router.json5 (mutual TLS on
# tls/0.0.0.0:$PORT with deploy/acl.json5 as its access control) and OUT_DIR/ROLE.json5 for each role
# (client mode, connecting to tls/ROUTER_NAME_OR_IP:$PORT with the role's certificate). PORT=7447.
# OUT_DIR must lie outside the source tree (or under deploy/certs/, which git ignores). Private keys are
# written 0600, the folder 0700. Run it again to add names or renew certificates: the CA is kept, so
# certificates issued before stay valid; delete ca-key.pem's folder to start a new PKI.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
port=${PORT:-7447}
out=${1:?usage: make-certs.sh OUT_DIR ROUTER_NAME_OR_IP [MORE...]}; shift
[ $# -ge 1 ] || { echo "make-certs.sh: give the router's DNS names and/or IP addresses" >&2; exit 2; }
roles=(camera reasoner arm operator recorder viewer)
days=${DAYS:-825}
umask 077
mkdir -p "$out"; chmod 700 "$out"; cd "$out"
if [ ! -f ca-key.pem ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 3650 \
    -keyout ca-key.pem -out ca.pem -subj "/CN=oracle-cell-ca" 2>/dev/null
  echo "new CA: $out/ca.pem (keep ca-key.pem offline once the certificates are made)"
else
  echo "keeping the CA in $out"
fi
san_of() {  # each argument as DNS:name or IP:address
  local list=() n
  for n in "$@"; do
    if [[ $n =~ ^[0-9.]+$ || $n == *:* ]]; then list+=("IP:$n"); else list+=("DNS:$n"); fi
  done
  (IFS=,; echo "${list[*]}")
}
issue() {  # name, common name, SAN list
  local name=$1 cn=$2 san=$3
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -keyout "$name-key.pem" -out "$name.csr" \
    -subj "/CN=$cn" 2>/dev/null
  printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$san" > "$name.ext"
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days "$days" \
    -out "$name.pem" -extfile "$name.ext" 2>/dev/null
  rm -f "$name.csr" "$name.ext"
  chmod 600 "$name-key.pem"; chmod 644 "$name.pem"
  echo "$name: CN=$cn, $san"
}
issue router "$1" "$(san_of "$@")"
for role in "${roles[@]}"; do issue "$role" "$role" "DNS:$role"; done
chmod 644 ca.pem; chmod 600 ca-key.pem
dir=$(pwd)
# SHM off: between machines it is never used, and namespaces on one machine must not share /dev/shm.
{
  echo '// Made by deploy/make-certs.sh: the router, mutual TLS, least privilege by certificate common name.'
  echo '{ mode: "router", listen: { endpoints: ["tls/0.0.0.0:'"$port"'"] }, scouting: { multicast: { enabled: false } },'
  echo '  transport: { shared_memory: { enabled: false }, link: { tls: { root_ca_certificate: "'"$dir"'/ca.pem",'
  echo '    listen_private_key: "'"$dir"'/router-key.pem", listen_certificate: "'"$dir"'/router.pem", enable_mtls: true } } },'
  echo '  access_control:'
  cat "$here/acl.json5"
  echo '}'
} > router.json5
for role in "${roles[@]}"; do
  cat > "$role.json5" <<CONF
// Made by deploy/make-certs.sh: the $role's client config (its certificate is its identity at the router).
{ mode: "client",
  connect: { endpoints: ["tls/$1:$port"], retry: { period_init_ms: 100, period_max_ms: 250, period_increase_factor: 2 } },
  scouting: { multicast: { enabled: false } },
  transport: { shared_memory: { enabled: false }, link: { tls: { root_ca_certificate: "$dir/ca.pem",
    connect_private_key: "$dir/$role-key.pem", connect_certificate: "$dir/$role.pem", enable_mtls: true } } } }
CONF
done
chmod 644 ./*.json5
echo "certificates and configs in $out (router.json5, ROLE.json5)"
