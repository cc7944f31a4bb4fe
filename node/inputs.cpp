#include "inputs.hpp"

#include "stream/curve.hpp"
#include "stream/log.hpp"
#include "stream/wire.hpp"

namespace kinespec::node {

using stream::log;
using stream::LogLevel;

InputSet::InputSet(zmq::context_t& ctx, const InputOptions& o, stream::MessageInput::Take take,
                   const BindPull& bind_pull)
    : signed_(o.udp_key_file), take_(std::move(take)) {
  for (const auto& ep : o.zmq_pull) {
    auto s = std::make_unique<zmq::socket_t>(ctx, zmq::socket_type::pull);
    // per connected peer: PUSH waits when it is reached (nothing is lost), and it bounds what a
    // peer can make the node hold to 10000 x kMaxMessageBytes
    s->set(zmq::sockopt::rcvhwm, 10000);
    // a peer sending bigger messages is disconnected by ZeroMQ before they are buffered: without
    // the limit they are buffered whole (a PUSH peer's 300 MiB messages: 730 MiB of node)
    s->set(zmq::sockopt::maxmsgsize, std::int64_t(stream::kMaxMessageBytes));
    s->set(zmq::sockopt::linger, 0);
    pull_endpoints_.push_back(bind_pull ? bind_pull(*s, ep) : stream::bind_socket(*s, ep));
    add(stream::make_zmq_input(std::move(s), "zmq pull " + pull_endpoints_.back()));
  }
  for (const auto& ep : o.zmq_sub) {
    auto s = std::make_unique<zmq::socket_t>(ctx, zmq::socket_type::sub);
    s->set(zmq::sockopt::rcvhwm, 100000);
    s->set(zmq::sockopt::maxmsgsize, std::int64_t(stream::kMaxMessageBytes));
    s->set(zmq::sockopt::linger, 0);
    s->set(zmq::sockopt::subscribe, "");
    stream::connect_socket(*s, ep);
    add(stream::make_zmq_input(std::move(s), "zmq sub " + ep));
  }
  open_udp(o);
}

void InputSet::open_udp(const InputOptions& o) {
  for (const auto& ep : o.udp) {
    auto input = std::make_unique<stream::UdpInput>(
        std::make_unique<stream::UdpReceiver>(ep, o.udp_buffer_bytes));
    stream::UdpReceiver& r = input->receiver();
    udp_.push_back(&r);
    inputs_.push_back(std::move(input));
    // (a datagram is checked with --udp-key before it is taken; the socket's name, for the
    // log lines of refusals, is made once here, not a datagram)
    if (signed_.enabled())
      takes_.push_back([this, where = r.describe()](std::string_view d, std::uint64_t t,
                                                    std::uint64_t src) {
        if (const auto bytes = signed_.open(d, t, where)) take_(*bytes, t, src);
      });
    else
      takes_.push_back(take_);
    if (!signed_.enabled() && !stream::is_local_endpoint(ep))
      log(LogLevel::warn, ep + " can be reached from other machines and has no --udp-key: "
                               "anyone who reaches it can send frames");
    // Without privilege the kernel sets at most net.core.rmem_max.
    const int got = r.receive_buffer_bytes();
    if (got < o.udp_buffer_bytes)
      log(LogLevel::warn, r.describe() + ": receive buffer of " + std::to_string(got >> 20) +
                              " MiB, not the " + std::to_string(o.udp_buffer_bytes >> 20) +
                              " MiB asked: a stall of the node loses datagrams sooner (raise "
                              "net.core.rmem_max, or run with CAP_NET_ADMIN)");
  }
}

void InputSet::add(std::unique_ptr<stream::MessageInput> input) {
  inputs_.push_back(std::move(input));
  takes_.push_back(take_);
}

void InputSet::receive(const stream::Poller& poller) {
  for (std::size_t i = 0; i < inputs_.size(); ++i)
    if (const short ready = poller.revents(i)) inputs_[i]->receive(ready, takes_[i]);
}

void InputSet::end_round() {
  for (auto& in : inputs_) in->end_round();
}

std::vector<std::string> InputSet::udp_endpoints() const {
  std::vector<std::string> v;
  for (const auto* u : udp_) v.push_back(u->describe());
  return v;
}

}  // namespace kinespec::node
