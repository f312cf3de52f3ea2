#!/usr/bin/env bash
# User/password logins for sites without client certificates, over TLS (the router still proves itself
# with the certificate deploy/make-certs.sh made; clients log in by name and password instead of a
# certificate). One login per role, with a random password; deploy/acl.json5 grants each its rights.
#
# Usage: deploy/make-logins.sh OUT_DIR ROUTER_NAME_OR_IP   (OUT_DIR: the one make-certs.sh filled)
# Writes OUT_DIR/credentials.txt (the router's dictionary), OUT_DIR/router-logins.json5, and
# OUT_DIR/ROLE-login.json5 for each role: all 0600, since they hold passwords. Run again to rotate every
# password (then restart the router and hand the new files to the agents).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
port=${PORT:-7447}
out=${1:?usage: make-logins.sh OUT_DIR ROUTER_NAME_OR_IP}; host=${2:?router name or IP}
[ -f "$out/router.pem" ] || { echo "make-logins.sh: no $out/router.pem: run deploy/make-certs.sh $out $host first" >&2; exit 2; }
roles=(camera reasoner arm operator recorder viewer)
umask 077
cd "$out"; dir=$(pwd)
: > credentials.txt
for role in "${roles[@]}"; do
  password=$(openssl rand -hex 16)
  echo "$role:$password" >> credentials.txt
  cat > "$role-login.json5" <<CONF
// Made by deploy/make-logins.sh: the $role's login (keep this file 0600).
{ mode: "client",
  connect: { endpoints: ["tls/$host:$port"], retry: { period_init_ms: 100, period_max_ms: 250, period_increase_factor: 2 } },
  scouting: { multicast: { enabled: false } },
  transport: { shared_memory: { enabled: false }, auth: { usrpwd: { user: "$role", password: "$password" } },
    link: { tls: { root_ca_certificate: "$dir/ca.pem" } } } }
CONF
done
{
  echo '// Made by deploy/make-logins.sh: the router, TLS + user/password, least privilege by login.'
  echo '{ mode: "router", listen: { endpoints: ["tls/0.0.0.0:'"$port"'"] }, scouting: { multicast: { enabled: false } },'
  echo '  transport: { shared_memory: { enabled: false }, auth: { usrpwd: { dictionary_file: "'"$dir"'/credentials.txt" } },'
  echo '    link: { tls: { listen_private_key: "'"$dir"'/router-key.pem", listen_certificate: "'"$dir"'/router.pem" } } },'
  echo '  access_control:'
  cat "$here/acl.json5"
  echo '}'
} > router-logins.json5
chmod 600 credentials.txt router-logins.json5 ./*-login.json5
echo "logins in $out: credentials.txt, router-logins.json5, ROLE-login.json5"
